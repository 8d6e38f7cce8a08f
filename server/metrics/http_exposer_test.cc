#include "server/metrics/http_exposer.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"

namespace rigless::metrics {
namespace {

using std::chrono::milliseconds;
using std::chrono::steady_clock;

// A connected, blocking client socket with a receive timeout, so that a server bug fails
// the test instead of hanging it.
int Connect(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  EXPECT_GE(fd, 0);
  timeval timeout{10, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout));
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof(address)), 0);
  return fd;
}

void SendAll(int fd, const std::string& data) {
  size_t sent = 0;
  while (sent < data.size()) {
    const ssize_t n = send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    ASSERT_GT(n, 0) << "send failed: " << errno;
    sent += static_cast<size_t>(n);
  }
}

// Everything the server sends until it closes the connection.
std::string ReadAll(int fd) {
  std::string data;
  char buffer[4096];
  while (true) {
    const ssize_t n = recv(fd, buffer, sizeof(buffer), 0);
    if (n <= 0) {
      EXPECT_EQ(n, 0) << "recv failed (timeout?): errno " << errno;
      break;
    }
    data.append(buffer, static_cast<size_t>(n));
  }
  return data;
}

struct HttpResponse {
  int status = 0;
  std::map<std::string, std::string> headers;
  std::string body;
};

HttpResponse ParseResponse(const std::string& raw) {
  HttpResponse response;
  const size_t head_end = raw.find("\r\n\r\n");
  EXPECT_NE(head_end, std::string::npos) << raw;
  if (head_end == std::string::npos) return response;
  std::istringstream head(raw.substr(0, head_end));
  std::string line;
  std::getline(head, line);
  EXPECT_EQ(line.substr(0, 9), "HTTP/1.1 ") << line;
  response.status = std::atoi(line.substr(9, 3).c_str());
  while (std::getline(head, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const size_t colon = line.find(": ");
    EXPECT_NE(colon, std::string::npos) << line;
    response.headers[line.substr(0, colon)] = line.substr(colon + 2);
  }
  response.body = raw.substr(head_end + 4);
  return response;
}

// Sends `request` as is and returns the parsed answer.
HttpResponse Request(int port, const std::string& request) {
  const int fd = Connect(port);
  SendAll(fd, request);
  const std::string raw = ReadAll(fd);
  close(fd);
  return ParseResponse(raw);
}

HttpResponse Get(int port, const std::string& path) {
  return Request(port, "GET " + path + " HTTP/1.1\r\nHost: localhost\r\nAccept: */*\r\n\r\n");
}

// The samples of a text-format body, series ("name{labels}") to value, checking that every
// line is a comment or "series value" with a value that parses completely.
std::map<std::string, double> ParseSamples(const std::string& body) {
  std::map<std::string, double> samples;
  std::istringstream lines(body);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.rfind("# ", 0) == 0) continue;
    const size_t space = line.rfind(' ');
    EXPECT_NE(space, std::string::npos) << line;
    if (space == std::string::npos) continue;
    const std::string value = line.substr(space + 1);
    char* end = nullptr;
    double parsed = HUGE_VAL;
    if (value != "+Inf") {
      parsed = std::strtod(value.c_str(), &end);
      EXPECT_EQ(*end, '\0') << line;
    }
    samples[line.substr(0, space)] = parsed;
  }
  EXPECT_FALSE(body.empty() || body.back() != '\n');
  return samples;
}

class ExposerTest : public testing::Test {
 protected:
  void SetUp() override {
    requests_ = &registry_.AddCounter("test_requests_total", "Requests.", {"code"});
    registry_.AddHistogram("test_latency_seconds", "Latency.", {}, DefaultLatencyBuckets())
        .WithLabels({})
        .Observe(0.003);
    StartExposer(ExposerOptions());
  }

  void StartExposer(const ExposerOptions& options) {
    exposer_.reset();
    absl::StatusOr<std::unique_ptr<Exposer>> exposer =
        Exposer::Start("127.0.0.1:0", registry_, options);
    ASSERT_TRUE(exposer.ok()) << exposer.status();
    exposer_ = std::move(*exposer);
    ASSERT_GT(exposer_->port(), 0);
  }

  Registry registry_;
  Family<Counter>* requests_ = nullptr;
  std::unique_ptr<Exposer> exposer_;
};

TEST_F(ExposerTest, ServesMetricsThatFollowTheRegistry) {
  requests_->WithLabels({"OK"}).Increment();
  HttpResponse response = Get(exposer_->port(), "/metrics");
  EXPECT_EQ(response.status, 200);
  EXPECT_EQ(response.headers["Content-Type"], "text/plain; version=0.0.4; charset=utf-8");
  EXPECT_EQ(response.headers["Connection"], "close");
  EXPECT_EQ(response.headers["Content-Length"], std::to_string(response.body.size()));
  EXPECT_EQ(response.body, registry_.Serialize());
  std::map<std::string, double> samples = ParseSamples(response.body);
  EXPECT_EQ(samples["test_requests_total{code=\"OK\"}"], 1);
  EXPECT_EQ(samples["test_latency_seconds_bucket{le=\"0.0025\"}"], 0);
  EXPECT_EQ(samples["test_latency_seconds_bucket{le=\"0.005\"}"], 1);
  EXPECT_EQ(samples["test_latency_seconds_count"], 1);

  requests_->WithLabels({"OK"}).Increment(41);
  requests_->WithLabels({"INTERNAL"}).Increment();
  samples = ParseSamples(Get(exposer_->port(), "/metrics?scrape=2").body);
  EXPECT_EQ(samples["test_requests_total{code=\"OK\"}"], 42);
  EXPECT_EQ(samples["test_requests_total{code=\"INTERNAL\"}"], 1);
}

TEST_F(ExposerTest, HealthzAndHead) {
  HttpResponse health = Get(exposer_->port(), "/healthz");
  EXPECT_EQ(health.status, 200);
  EXPECT_EQ(health.body, "ok");

  const HttpResponse head = Request(exposer_->port(), "HEAD /metrics HTTP/1.0\r\n\r\n");
  EXPECT_EQ(head.status, 200);
  EXPECT_EQ(head.body, "");
  EXPECT_EQ(head.headers.at("Content-Length"), std::to_string(registry_.Serialize().size()));

  // Bare LF line ends and the absolute form of the target are accepted.
  EXPECT_EQ(Request(exposer_->port(), "GET /healthz HTTP/1.0\n\n").status, 200);
  EXPECT_EQ(Request(exposer_->port(), "GET http://h:1/healthz HTTP/1.1\r\n\r\n").status, 200);
}

TEST_F(ExposerTest, ErrorStatuses) {
  const int port = exposer_->port();
  EXPECT_EQ(Get(port, "/").status, 404);
  EXPECT_EQ(Get(port, "/metricsx").status, 404);
  EXPECT_EQ(Get(port, "/metrics/").status, 404);
  const HttpResponse post = Request(port, "POST /metrics HTTP/1.1\r\nContent-Length: 0\r\n\r\n");
  EXPECT_EQ(post.status, 405);
  EXPECT_EQ(post.headers.at("Allow"), "GET, HEAD");
  EXPECT_EQ(Request(port, "garbage\r\n\r\n").status, 400);
  EXPECT_EQ(Request(port, "GET /metrics\r\n\r\n").status, 400);
  EXPECT_EQ(Request(port, "GET  /metrics HTTP/1.1\r\n\r\n").status, 400);
  EXPECT_EQ(Request(port, "GET metrics HTTP/1.1\r\n\r\n").status, 400);
  EXPECT_EQ(Request(port, "GET /metrics FTP/1.0\r\n\r\n").status, 400);
  EXPECT_EQ(Request(port, "GET /metrics HTTP/2.0\r\n\r\n").status, 505);
}

TEST_F(ExposerTest, IncompleteRequestThenHalfCloseIs400) {
  const int fd = Connect(exposer_->port());
  SendAll(fd, "GET /metrics HTTP/1.1\r\n");
  shutdown(fd, SHUT_WR);
  EXPECT_EQ(ParseResponse(ReadAll(fd)).status, 400);
  close(fd);
}

TEST_F(ExposerTest, OversizedRequestIs431) {
  const std::string big =
      "GET /metrics HTTP/1.1\r\nX-Padding: " + std::string(64 * 1024, 'a') + "\r\n\r\n";
  const HttpResponse response = Request(exposer_->port(), big);
  EXPECT_EQ(response.status, 431);

  // A head just under the cap is still served.
  const std::string prefix = "GET /healthz HTTP/1.1\r\nX-Padding: ";
  const std::string fits = prefix + std::string(8 * 1024 - prefix.size() - 4, 'a') + "\r\n\r\n";
  ASSERT_EQ(fits.size(), 8u * 1024);
  EXPECT_EQ(Request(exposer_->port(), fits).status, 200);
  EXPECT_EQ(Request(exposer_->port(), "x" + fits).status, 431);
}

TEST_F(ExposerTest, SilentClientsDoNotBlockScrapesAndAreTimedOut) {
  ExposerOptions options;
  options.read_timeout = milliseconds(1000);
  StartExposer(options);
  const int silent = Connect(exposer_->port());
  const int slow = Connect(exposer_->port());
  SendAll(slow, "GET /metr");  // never finishes its request

  const steady_clock::time_point start = steady_clock::now();
  EXPECT_EQ(Get(exposer_->port(), "/metrics").status, 200);
  EXPECT_LT(steady_clock::now() - start, milliseconds(900)) << "the scrape waited for others";

  // Both are closed, unanswered, once their read timeout passes.
  EXPECT_EQ(ReadAll(silent), "");
  EXPECT_EQ(ReadAll(slow), "");
  const auto waited = steady_clock::now() - start;
  EXPECT_GE(waited, milliseconds(900));
  EXPECT_LT(waited, milliseconds(5000));
  close(silent);
  close(slow);
}

TEST_F(ExposerTest, ConnectionLimitOnlyDelaysUntilTimeouts) {
  ExposerOptions options;
  options.read_timeout = milliseconds(300);
  options.max_connections = 2;
  StartExposer(options);
  const int a = Connect(exposer_->port());
  const int b = Connect(exposer_->port());
  // Both slots are held by silent clients: this scrape waits in the backlog until they
  // time out, and is then served.
  const steady_clock::time_point start = steady_clock::now();
  EXPECT_EQ(Get(exposer_->port(), "/metrics").status, 200);
  EXPECT_LT(steady_clock::now() - start, milliseconds(5000));
  close(a);
  close(b);
}

TEST_F(ExposerTest, ConcurrentScrapes) {
  requests_->WithLabels({"OK"}).Increment(5);
  std::vector<std::thread> threads;
  std::atomic<int> ok{0};
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 25; ++i) {
        const HttpResponse response = Get(exposer_->port(), "/metrics");
        if (response.status == 200 &&
            ParseSamples(response.body)["test_requests_total{code=\"OK\"}"] == 5) {
          ++ok;
        }
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(ok.load(), 8 * 25);
}

TEST_F(ExposerTest, LargeResponseToASlowReader) {
  Family<Gauge>& many = registry_.AddGauge("test_many", "Many series.", {"id"});
  for (int i = 0; i < 50000; ++i) many.WithLabels({std::to_string(i)}).Set(i);
  const std::string expected = registry_.Serialize();
  ASSERT_GT(expected.size(), 1024u * 1024);  // more than one send() usually takes

  const int fd = Connect(exposer_->port());
  SendAll(fd, "GET /metrics HTTP/1.1\r\n\r\n");
  std::this_thread::sleep_for(milliseconds(200));  // let the server hit a full buffer
  // Meanwhile the server keeps serving others.
  EXPECT_EQ(Get(exposer_->port(), "/healthz").status, 200);
  EXPECT_EQ(ParseResponse(ReadAll(fd)).body, expected);
  close(fd);
}

TEST_F(ExposerTest, DestructorReturnsWithOpenConnections) {
  const int fd = Connect(exposer_->port());
  SendAll(fd, "GET /met");
  std::this_thread::sleep_for(milliseconds(50));
  const steady_clock::time_point start = steady_clock::now();
  exposer_.reset();
  EXPECT_LT(steady_clock::now() - start, milliseconds(1000));
  EXPECT_EQ(ReadAll(fd), "");  // closed, not left hanging
  close(fd);
}

TEST(ExposerStartTest, RejectsMalformedAddresses) {
  Registry registry;
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"x", "metrics address 'x' is not host:port"},
      {"9090", "metrics address '9090' is not host:port"},
      {":9090", "is not host:port"},
      {"127.0.0.1:", "is not host:port"},
      {"127.0.0.1:99999", "has an invalid port '99999'"},
      {"127.0.0.1:-1", "has an invalid port '-1'"},
      {"127.0.0.1:http", "has an invalid port 'http'"},
      {"example.com:9090", "has host 'example.com', which is not an IPv4 address"},
      {"[::1]:9090", "which is not an IPv4 address"},
      {"256.0.0.1:9090", "which is not an IPv4 address"},
  };
  for (const auto& [address, message] : cases) {
    absl::StatusOr<std::unique_ptr<Exposer>> exposer = Exposer::Start(address, registry);
    ASSERT_FALSE(exposer.ok()) << address;
    EXPECT_EQ(exposer.status().code(), absl::StatusCode::kInvalidArgument) << address;
    EXPECT_NE(exposer.status().message().find(message), absl::string_view::npos)
        << exposer.status();
  }
}

TEST(ExposerStartTest, LocalhostAndPortInUse) {
  Registry registry;
  absl::StatusOr<std::unique_ptr<Exposer>> first = Exposer::Start("localhost:0", registry);
  ASSERT_TRUE(first.ok()) << first.status();
  const std::string taken = "127.0.0.1:" + std::to_string((*first)->port());
  absl::StatusOr<std::unique_ptr<Exposer>> second = Exposer::Start(taken, registry);
  ASSERT_FALSE(second.ok());
  EXPECT_NE(second.status().message().find("cannot bind metrics address '" + taken + "'"),
            absl::string_view::npos)
      << second.status();
}

TEST(ExposerStartTest, RejectsBadOptions) {
  Registry registry;
  ExposerOptions options;
  options.max_connections = 0;
  EXPECT_EQ(Exposer::Start("127.0.0.1:0", registry, options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rigless::metrics

#include "server/metrics/http_exposer.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace rigless::metrics {
namespace {

using Clock = std::chrono::steady_clock;

// After the answer is sent we stop writing and read (discarding) whatever the client
// still sends, until it closes or this long has passed: closing a socket with unread
// input makes the kernel send RST, which can destroy the answer before the client reads
// it (the 431 case, where the client is typically still sending).
constexpr std::chrono::milliseconds kDrainTime{1000};
constexpr size_t kMaxDrainBytes = 1 << 20;
// Pause before retrying accept() when out of descriptors or memory, rather than spinning
// on a listening socket that stays readable.
constexpr std::chrono::milliseconds kAcceptBackoff{100};

absl::Status AddressError(const std::string& address, const std::string& why) {
  return absl::InvalidArgumentError(absl::StrCat("metrics address '", address, "' ", why));
}

absl::StatusOr<sockaddr_in> ParseBindAddress(const std::string& address) {
  const size_t colon = address.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == address.size()) {
    return AddressError(address, "is not host:port (e.g. 0.0.0.0:9090 or 127.0.0.1:0)");
  }
  const std::string host = address.substr(0, colon);
  const std::string port_text = address.substr(colon + 1);
  const bool all_digits =
      std::all_of(port_text.begin(), port_text.end(), [](char c) { return c >= '0' && c <= '9'; });
  if (!all_digits || port_text.size() > 5 || std::stoi(port_text) > 65535) {
    return AddressError(address, absl::StrCat("has an invalid port '", port_text,
                                              "' (a decimal number from 0 to 65535)"));
  }
  sockaddr_in result{};
  result.sin_family = AF_INET;
  result.sin_port = htons(static_cast<uint16_t>(std::stoi(port_text)));
  const std::string numeric_host = host == "localhost" ? "127.0.0.1" : host;
  if (inet_pton(AF_INET, numeric_host.c_str(), &result.sin_addr) != 1) {
    return AddressError(address, absl::StrCat("has host '", host,
                                              "', which is not an IPv4 address (e.g. 0.0.0.0)"));
  }
  return result;
}

// Position just past the blank line that ends the request head, or npos. Bare "\n" line
// ends are accepted too (RFC 9112 §2.2 allows a server to).
size_t FindHeadEnd(std::string_view data) {
  const size_t crlf = data.find("\r\n\r\n");
  const size_t lf = data.find("\n\n");
  if (crlf == std::string_view::npos && lf == std::string_view::npos) return std::string_view::npos;
  if (lf == std::string_view::npos || (crlf != std::string_view::npos && crlf < lf)) {
    return crlf + 4;
  }
  return lf + 2;
}

std::string Response(int status, std::string_view reason, std::string_view content_type,
                     std::string_view body, bool head_only, std::string_view extra_headers = "") {
  std::string out = absl::StrCat("HTTP/1.1 ", status, " ", std::string(reason),
                                 "\r\nContent-Type: ", std::string(content_type),
                                 "\r\nContent-Length: ", body.size(), "\r\n");
  out.append(extra_headers);
  out.append("Connection: close\r\n\r\n");
  if (!head_only) out.append(body);
  return out;
}

// `head_only`: the answer to a HEAD request, which must not carry the body.
std::string ErrorResponse(int status, std::string_view reason, bool head_only = false,
                          std::string_view extra_headers = "") {
  std::string body = absl::StrCat(std::string(reason), "\n");
  for (char& c : body) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return Response(status, reason, "text/plain; charset=utf-8", body, head_only, extra_headers);
}

// The complete answer to the request head `head` (request line and headers).
std::string Answer(std::string_view head, const Registry& registry) {
  const std::string_view line = head.substr(0, head.find('\n'));
  const std::string_view request_line =
      !line.empty() && line.back() == '\r' ? line.substr(0, line.size() - 1) : line;
  const size_t space1 = request_line.find(' ');
  const size_t space2 =
      space1 == std::string_view::npos ? space1 : request_line.find(' ', space1 + 1);
  if (space2 == std::string_view::npos ||
      request_line.find(' ', space2 + 1) != std::string_view::npos || space1 == 0 ||
      space2 == space1 + 1) {
    return ErrorResponse(400, "Bad Request");
  }
  const std::string_view method = request_line.substr(0, space1);
  std::string_view target = request_line.substr(space1 + 1, space2 - space1 - 1);
  const std::string_view version = request_line.substr(space2 + 1);
  const bool head_only = method == "HEAD";
  if (version.substr(0, 5) != "HTTP/") return ErrorResponse(400, "Bad Request");
  if (version != "HTTP/1.0" && version != "HTTP/1.1") {
    return ErrorResponse(505, "HTTP Version Not Supported", head_only);
  }
  // Absolute form ("GET http://host:9090/metrics"), which HTTP/1.1 servers must accept.
  for (std::string_view scheme : {"http://", "https://"}) {
    if (target.substr(0, scheme.size()) == scheme) {
      const size_t path = target.find('/', scheme.size());
      target = path == std::string_view::npos ? "/" : target.substr(path);
    }
  }
  if (target.empty() || target.front() != '/') {
    return ErrorResponse(400, "Bad Request", head_only);
  }
  const std::string_view path = target.substr(0, target.find_first_of("?#"));

  const bool known = path == "/metrics" || path == "/healthz";
  if (!known) return ErrorResponse(404, "Not Found", head_only);
  if (method != "GET" && !head_only) {
    return ErrorResponse(405, "Method Not Allowed", head_only, "Allow: GET, HEAD\r\n");
  }
  if (path == "/healthz") {
    return Response(200, "OK", "text/plain; charset=utf-8", "ok", head_only);
  }
  return Response(200, "OK", "text/plain; version=0.0.4; charset=utf-8", registry.Serialize(),
                  head_only);
}

struct Connection {
  enum class State { kReading, kWriting, kDraining };

  int fd = -1;  // -1 once closed
  State state = State::kReading;
  Clock::time_point deadline;
  std::string request;   // the head received so far (at most max_request_bytes + 1)
  std::string response;  // the answer being sent
  size_t sent = 0;
  size_t drained = 0;

  void Close() {
    if (fd >= 0) close(fd);
    fd = -1;
  }
};

// Switches `c` to sending `response`.
void StartWriting(Connection& c, std::string response, std::chrono::milliseconds write_timeout) {
  c.state = Connection::State::kWriting;
  c.response = std::move(response);
  c.deadline = Clock::now() + write_timeout;
}

void OnReadable(Connection& c, const Registry& registry, const ExposerOptions& options) {
  char buffer[4096];
  if (c.state == Connection::State::kDraining) {
    const ssize_t n = recv(c.fd, buffer, sizeof(buffer), 0);
    if (n > 0) {
      c.drained += static_cast<size_t>(n);
      if (c.drained > kMaxDrainBytes) c.Close();
    } else if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
      c.Close();
    }
    return;
  }
  // Never hold more than one byte past the cap: that byte is what proves "too large".
  const size_t room = options.max_request_bytes + 1 - c.request.size();
  const ssize_t n = recv(c.fd, buffer, std::min(room, sizeof(buffer)), 0);
  if (n < 0) {
    if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) c.Close();
    return;
  }
  if (n == 0) {
    // The client finished sending without completing a request head. It may still read
    // (half-close), so tell it why; if it sent nothing at all there is nobody to tell.
    if (c.request.empty()) {
      c.Close();
    } else {
      StartWriting(c, ErrorResponse(400, "Bad Request"), options.write_timeout);
    }
    return;
  }
  c.request.append(buffer, static_cast<size_t>(n));
  const size_t head_end = FindHeadEnd(c.request);
  if (head_end != std::string::npos && head_end <= options.max_request_bytes) {
    StartWriting(c, Answer(std::string_view(c.request).substr(0, head_end), registry),
                 options.write_timeout);
  } else if (c.request.size() > options.max_request_bytes) {
    StartWriting(c, ErrorResponse(431, "Request Header Fields Too Large"), options.write_timeout);
  }
}

void OnWritable(Connection& c) {
  while (c.sent < c.response.size()) {
    // MSG_NOSIGNAL: a client that went away must cost an EPIPE, not the process (SIGPIPE).
    const ssize_t n =
        send(c.fd, c.response.data() + c.sent, c.response.size() - c.sent, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) c.Close();
      return;
    }
    c.sent += static_cast<size_t>(n);
  }
  shutdown(c.fd, SHUT_WR);  // the client sees the end of the answer now
  c.state = Connection::State::kDraining;
  c.deadline = std::min(c.deadline, Clock::now() + kDrainTime);
  c.response.clear();
  c.response.shrink_to_fit();
}

}  // namespace

absl::StatusOr<std::unique_ptr<Exposer>> Exposer::Start(const std::string& bind_address,
                                                        const Registry& registry,
                                                        const ExposerOptions& options) {
  if (options.read_timeout.count() <= 0 || options.write_timeout.count() <= 0 ||
      options.max_request_bytes < 64 || options.max_connections < 1) {
    return absl::InvalidArgumentError(
        "ExposerOptions: timeouts must be > 0, max_request_bytes >= 64, max_connections >= 1");
  }
  absl::StatusOr<sockaddr_in> address = ParseBindAddress(bind_address);
  if (!address.ok()) return address.status();

  const int listen_fd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (listen_fd < 0) return absl::ErrnoToStatus(errno, "cannot create the metrics socket");
  // A restarted server must be able to bind while old connections sit in TIME_WAIT.
  const int one = 1;
  setsockopt(listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  if (bind(listen_fd, reinterpret_cast<const sockaddr*>(&*address), sizeof(*address)) != 0) {
    const int error = errno;
    close(listen_fd);
    return absl::ErrnoToStatus(error,
                               absl::StrCat("cannot bind metrics address '", bind_address, "'"));
  }
  sockaddr_in bound{};
  socklen_t bound_size = sizeof(bound);
  if (listen(listen_fd, 64) != 0 ||
      getsockname(listen_fd, reinterpret_cast<sockaddr*>(&bound), &bound_size) != 0) {
    const int error = errno;
    close(listen_fd);
    return absl::ErrnoToStatus(
        error, absl::StrCat("cannot listen on metrics address '", bind_address, "'"));
  }
  int wake[2];
  if (pipe2(wake, O_NONBLOCK | O_CLOEXEC) != 0) {
    const int error = errno;
    close(listen_fd);
    return absl::ErrnoToStatus(error, "cannot create the metrics server's wake-up pipe");
  }
  return std::unique_ptr<Exposer>(
      new Exposer(listen_fd, wake[0], wake[1], ntohs(bound.sin_port), registry, options));
}

Exposer::Exposer(int listen_fd, int wake_read_fd, int wake_write_fd, int port,
                 const Registry& registry, const ExposerOptions& options)
    : listen_fd_(listen_fd),
      wake_read_fd_(wake_read_fd),
      wake_write_fd_(wake_write_fd),
      port_(port),
      registry_(registry),
      options_(options),
      thread_([this] { Serve(); }) {}

Exposer::~Exposer() {
  const char byte = 0;
  while (write(wake_write_fd_, &byte, 1) < 0 && errno == EINTR) {
  }
  thread_.join();
  close(listen_fd_);
  close(wake_read_fd_);
  close(wake_write_fd_);
}

void Exposer::Serve() {
  std::vector<Connection> connections;
  std::vector<pollfd> fds;
  Clock::time_point accept_paused_until = Clock::time_point::min();
  while (true) {
    Clock::time_point now = Clock::now();
    for (Connection& c : connections) {
      if (now >= c.deadline) c.Close();
    }
    std::erase_if(connections, [](const Connection& c) { return c.fd < 0; });

    const bool can_accept = static_cast<int>(connections.size()) < options_.max_connections &&
                            now >= accept_paused_until;
    fds.clear();
    fds.push_back({wake_read_fd_, POLLIN, 0});
    fds.push_back({listen_fd_, static_cast<short>(can_accept ? POLLIN : 0), 0});
    Clock::time_point wake_at = Clock::time_point::max();
    if (!can_accept && now < accept_paused_until) wake_at = accept_paused_until;
    for (const Connection& c : connections) {
      const short events = c.state == Connection::State::kWriting ? POLLOUT : POLLIN;
      fds.push_back({c.fd, events, 0});
      wake_at = std::min(wake_at, c.deadline);
    }
    int timeout_ms = -1;
    if (wake_at != Clock::time_point::max()) {
      // Rounded up so that the deadline has passed when poll returns.
      timeout_ms =
          static_cast<int>(std::chrono::ceil<std::chrono::milliseconds>(wake_at - now).count());
      timeout_ms = std::max(timeout_ms, 0);
    }
    if (poll(fds.data(), fds.size(), timeout_ms) < 0) {
      // EINTR, or ENOMEM (the only other error possible here): retry, without spinning.
      if (errno != EINTR) std::this_thread::sleep_for(kAcceptBackoff);
      continue;
    }
    if (fds[0].revents != 0) break;

    for (size_t i = 0; i < connections.size(); ++i) {
      if (fds[i + 2].revents == 0) continue;
      Connection& c = connections[i];
      if (c.state == Connection::State::kWriting) {
        OnWritable(c);
      } else {
        OnReadable(c, registry_, options_);
        // Usually the socket can take the answer at once; saves a poll round trip.
        if (c.fd >= 0 && c.state == Connection::State::kWriting) OnWritable(c);
      }
    }

    if ((fds[1].revents & POLLIN) != 0) {
      now = Clock::now();
      while (static_cast<int>(connections.size()) < options_.max_connections) {
        const int fd = accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
        if (fd < 0) {
          if (errno == EMFILE || errno == ENFILE || errno == ENOBUFS || errno == ENOMEM) {
            accept_paused_until = now + kAcceptBackoff;
          }
          break;  // EAGAIN: backlog empty; ECONNABORTED and the like: retry next round
        }
        Connection c;
        c.fd = fd;
        c.deadline = now + options_.read_timeout;
        connections.push_back(std::move(c));
      }
    }
  }
  for (Connection& c : connections) c.Close();
}

}  // namespace rigless::metrics

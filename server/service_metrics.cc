#include "server/service_metrics.h"

#include <dirent.h>
#include <prometheus/metric_family.h>
#include <sys/resource.h>
#include <unistd.h>

#include <fstream>
#include <functional>
#include <sstream>
#include <utility>
#include <vector>

namespace rigless::server {
namespace {

using prometheus::Labels;
using Buckets = prometheus::Histogram::BucketBoundaries;

// Request and stage latencies: 0.5 ms to 10 s in a 1-2.5-5 progression (14 bounds; +Inf
// is implicit).
Buckets LatencyBuckets() {
  return {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
}

// The latency buckets and longer ones: mesh preparation of a large mesh takes tens of
// seconds, and a whole stream minutes to hours.
Buckets WithLongBuckets(const std::vector<double>& extra) {
  Buckets bounds = LatencyBuckets();
  bounds.insert(bounds.end(), extra.begin(), extra.end());
  return bounds;
}

// /proc/self/stat fields 14 and 15 (utime, stime) and 22 (starttime), in clock ticks.
// Field 2 (the command) may hold spaces and parentheses: parse after its last ')'.
bool ReadProcStat(double* cpu_ticks, double* start_ticks) {
  std::ifstream in("/proc/self/stat");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t close = text.rfind(')');
  if (close == std::string::npos) return false;
  std::istringstream fields(text.substr(close + 2));  // from field 3 (state) on
  std::string field;
  double utime = 0, stime = 0, start = 0;
  for (int i = 3; i <= 22 && (fields >> field); ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
    if (i == 22) start = std::stod(field);
  }
  *cpu_ticks = utime + stime;
  *start_ticks = start;
  return true;
}

double ProcessCpuSeconds() {
  double cpu = 0, start = 0;
  if (!ReadProcStat(&cpu, &start)) return 0;
  return cpu / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// Seconds since the epoch at which the process started: boot time (/proc/stat btime) plus
// the start's ticks since boot.
double ProcessStartTimeSeconds() {
  double cpu = 0, start = 0;
  if (!ReadProcStat(&cpu, &start)) return 0;
  std::ifstream in("/proc/stat");
  std::string key;
  double boot = 0;
  while (in >> key) {
    if (key == "btime") {
      in >> boot;
      break;
    }
    in.ignore(1 << 20, '\n');
  }
  return boot + start / static_cast<double>(sysconf(_SC_CLK_TCK));
}

double ResidentMemoryBytes() {
  std::ifstream in("/proc/self/statm");
  double size = 0, resident = 0;
  if (!(in >> size >> resident)) return 0;
  return resident * static_cast<double>(sysconf(_SC_PAGESIZE));
}

double VirtualMemoryBytes() {
  std::ifstream in("/proc/self/statm");
  double size = 0;
  if (!(in >> size)) return 0;
  return size * static_cast<double>(sysconf(_SC_PAGESIZE));
}

double OpenFds() {
  DIR* dir = opendir("/proc/self/fd");
  if (dir == nullptr) return 0;
  double n = 0;
  while (const dirent* entry = readdir(dir)) {
    if (entry->d_name[0] != '.') ++n;
  }
  closedir(dir);
  return n - 1;  // the descriptor opendir itself holds
}

double MaxFds() {
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur == RLIM_INFINITY) return 0;
  return static_cast<double>(limit.rlim_cur);
}

// Samples of a family read at scrape time: label set and value.
using Samples = std::vector<std::pair<Labels, double>>;

Samples One(double value) { return {{{}, value}}; }

}  // namespace

// Families whose samples a callback computes at every scrape. The list is complete when
// the constructor of ServiceMetrics returns and never changes after, so Collect (on the
// exposer's threads) needs no lock; each callback reads thread-safe stats.
class ServiceMetrics::ScrapeTime final : public prometheus::Collectable {
 public:
  using Callback = std::function<Samples()>;

  void AddCallbackCounter(std::string name, std::string help, Callback collect) {
    entries_.push_back(
        {std::move(name), std::move(help), prometheus::MetricType::Counter, std::move(collect)});
  }
  void AddCallbackGauge(std::string name, std::string help, Callback collect) {
    entries_.push_back(
        {std::move(name), std::move(help), prometheus::MetricType::Gauge, std::move(collect)});
  }

  std::vector<prometheus::MetricFamily> Collect() const override {
    std::vector<prometheus::MetricFamily> families;
    families.reserve(entries_.size());
    for (const Entry& entry : entries_) {
      prometheus::MetricFamily& family = families.emplace_back();
      family.name = entry.name;
      family.help = entry.help;
      family.type = entry.type;
      for (const auto& [labels, value] : entry.collect()) {
        prometheus::ClientMetric& metric = family.metric.emplace_back();
        for (const auto& [name, label_value] : labels) metric.label.push_back({name, label_value});
        if (entry.type == prometheus::MetricType::Counter) {
          metric.counter.value = value;
        } else {
          metric.gauge.value = value;
        }
      }
    }
    return families;
  }

 private:
  struct Entry {
    std::string name;
    std::string help;
    prometheus::MetricType type;
    Callback collect;
  };
  std::vector<Entry> entries_;
};

ServiceMetrics::ServiceMetrics(const ModelLabels& model, const MeshCache* cache,
                               const WorkerPool* pool, const PrepareQueue* prepare)
    : registry_(std::make_shared<prometheus::Registry>()),
      scrape_time_(std::make_shared<ScrapeTime>()),
      request_buckets_(WithLongBuckets({30, 60, 300, 900, 3600, 14400})),
      long_buckets_(WithLongBuckets({30, 60, 120, 300, 600})) {
  prometheus::Registry& r = *registry_;
  auto AddCounter = [&r](const std::string& name,
                         const std::string& help) -> prometheus::Family<prometheus::Counter>& {
    return prometheus::BuildCounter().Name(name).Help(help).Register(r);
  };
  auto AddGauge = [&r](const std::string& name,
                       const std::string& help) -> prometheus::Family<prometheus::Gauge>& {
    return prometheus::BuildGauge().Name(name).Help(help).Register(r);
  };
  auto AddHistogram = [&r](const std::string& name,
                           const std::string& help) -> prometheus::Family<prometheus::Histogram>& {
    return prometheus::BuildHistogram().Name(name).Help(help).Register(r);
  };
  // Families without labels get their only child now, so that they are exported as 0
  // before the first event.
  requests_ =
      &AddCounter("rigless_requests_total", "RPCs finished, by method and gRPC status code.");
  request_seconds_ = &AddHistogram(
      "rigless_request_seconds",
      "End-to-end time of RPCs, by method, from the server's first sight of the call to its "
      "status (a StreamTransfer: the whole stream).");
  stages_ = &AddHistogram(
      "rigless_stage_seconds",
      "Server time per stage: decode (a frame from the wire, or an upload from Draco), prepare "
      "(proxy, skinning and part codes of a new mesh), encoder, kabsch, decoder, refine, lbs "
      "(per frame), codec (encoding the result).");
  prepare_seconds_ = &AddHistogram("rigless_prepare_seconds",
                                   "Time a mesh preparation ran on a preparation thread "
                                   "(cancelled and failed ones included).")
                          .Add({}, long_buckets_);
  prepare_queue_seconds_ = &AddHistogram("rigless_prepare_queue_seconds",
                                         "Time a mesh preparation waited for a preparation thread.")
                                .Add({}, long_buckets_);
  frames_ = &AddCounter("rigless_frames_total", "Frames transferred.").Add({});
  prometheus::Family<prometheus::Counter>& lookups = AddCounter(
      "rigless_mesh_lookups_total",
      "Mesh ids asked about by HasMeshes, by whether this replica had them (present/missing): "
      "with affinity routing, missing ids are first sightings.");
  lookups_present_ = &lookups.Add({{"result", "present"}});
  lookups_missing_ = &lookups.Add({{"result", "missing"}});
  queue_ = &AddHistogram("rigless_queue_seconds", "Time work waited for a worker thread.")
                .Add({}, LatencyBuckets());
  streams_ = &AddGauge("rigless_streams_in_flight", "Open StreamTransfer calls.").Add({});
  frames_in_flight_ = &AddGauge("rigless_frames_in_flight",
                                "Frames queued or being computed (the autoscaling signal).")
                           .Add({});
  received_ =
      &AddCounter("rigless_received_bytes_total", "Protobuf bytes of request messages received.")
           .Add({});
  sent_ =
      &AddCounter("rigless_sent_bytes_total", "Protobuf bytes of response messages sent.").Add({});
  AddGauge("rigless_model_info", "The model this replica serves (value is always 1).")
      .Add({{"version", model.version},
            {"weights_sha256", model.weights_sha256},
            {"weights_format", model.weights_format}})
      .Set(1);

  ScrapeTime& s = *scrape_time_;
  s.AddCallbackCounter(
      "rigless_prepare_total",
      "Mesh preparations by how they ended: ok, failed (invalid mesh, over a limit), cancelled "
      "(every caller waiting for it had gone), timed_out (--prepare-timeout), rejected (every "
      "preparation thread busy and --prepare-queue full: RESOURCE_EXHAUSTED).",
      [prepare] {
        const PrepareQueueStats q = prepare->stats();
        return Samples{{{{"result", "ok"}}, static_cast<double>(q.ok)},
                       {{{"result", "failed"}}, static_cast<double>(q.failed)},
                       {{{"result", "cancelled"}}, static_cast<double>(q.cancelled)},
                       {{{"result", "timed_out"}}, static_cast<double>(q.timed_out)},
                       {{{"result", "rejected"}}, static_cast<double>(q.rejected)}};
      });
  s.AddCallbackGauge("rigless_prepare_queue_length",
                     "Mesh preparations waiting for a preparation thread.",
                     [prepare] { return One(static_cast<double>(prepare->stats().queued)); });
  s.AddCallbackGauge("rigless_prepare_running", "Mesh preparations running now.",
                     [prepare] { return One(prepare->stats().running); });
  s.AddCallbackCounter("rigless_cache_hits_total", "Prepared-mesh lookups answered from the cache.",
                       [cache] { return One(static_cast<double>(cache->stats().hits)); });
  s.AddCallbackCounter(
      "rigless_cache_misses_total",
      "Prepared-mesh lookups that had to rebuild from the cached upload or found nothing.",
      [cache] { return One(static_cast<double>(cache->stats().misses)); });
  s.AddCallbackCounter("rigless_cache_evictions_total",
                       "Cache entries (uploads or prepared meshes) evicted for the budget.",
                       [cache] { return One(static_cast<double>(cache->stats().evictions)); });
  s.AddCallbackCounter("rigless_cache_builds_total", "Meshes prepared.",
                       [cache] { return One(static_cast<double>(cache->stats().builds)); });
  s.AddCallbackGauge(
      "rigless_cache_bytes", "Bytes held by the mesh cache, by kind (upload, prepared).", [cache] {
        const MeshCacheStats c = cache->stats();
        return Samples{{{{"kind", "upload"}}, static_cast<double>(c.upload_bytes)},
                       {{{"kind", "prepared"}}, static_cast<double>(c.prepared_bytes)}};
      });
  s.AddCallbackGauge("rigless_cache_entries", "Prepared meshes cached, by state.", [cache] {
    const MeshCacheStats c = cache->stats();
    return Samples{{{{"state", "all"}}, static_cast<double>(c.prepared_entries)},
                   {{{"state", "pinned"}}, static_cast<double>(c.pinned_entries)}};
  });
  s.AddCallbackGauge("rigless_worker_queue_length", "Tasks waiting for a worker thread.",
                     [pool] { return One(static_cast<double>(pool->queued())); });
  s.AddCallbackGauge("rigless_workers_busy", "Worker threads running a task.",
                     [pool] { return One(static_cast<double>(pool->busy())); });

  s.AddCallbackGauge("process_resident_memory_bytes", "Resident memory size in bytes.",
                     [] { return One(ResidentMemoryBytes()); });
  s.AddCallbackGauge("process_virtual_memory_bytes", "Virtual memory size in bytes.",
                     [] { return One(VirtualMemoryBytes()); });
  s.AddCallbackCounter("process_cpu_seconds_total",
                       "Total user and system CPU time spent in seconds.",
                       [] { return One(ProcessCpuSeconds()); });
  s.AddCallbackGauge("process_open_fds", "Number of open file descriptors.",
                     [] { return One(OpenFds()); });
  s.AddCallbackGauge("process_max_fds", "Maximum number of open file descriptors.",
                     [] { return One(MaxFds()); });
  const double start_time = ProcessStartTimeSeconds();
  s.AddCallbackGauge("process_start_time_seconds",
                     "Start time of the process since unix epoch in seconds.",
                     [start_time] { return One(start_time); });
}

ServiceMetrics::~ServiceMetrics() = default;

std::shared_ptr<prometheus::Collectable> ServiceMetrics::scrape_time() const {
  return scrape_time_;
}

void ServiceMetrics::Request(std::string_view method, grpc::StatusCode code, double seconds) {
  requests_->Add({{"method", std::string(method)}, {"code", std::string(StatusCodeName(code))}})
      .Increment();
  request_seconds_->Add({{"method", std::string(method)}}, request_buckets_).Observe(seconds);
}

// How it ended is counted by rigless_prepare_total, from the queue's own counters.
void ServiceMetrics::Prepare(PrepareResult, double queue_seconds, double build_seconds) {
  prepare_queue_seconds_->Observe(queue_seconds);
  if (build_seconds >= 0) prepare_seconds_->Observe(build_seconds);
}

void ServiceMetrics::Stage(std::string_view stage, double seconds) {
  stages_->Add({{"stage", std::string(stage)}}, long_buckets_).Observe(seconds);
}

std::string_view StatusCodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::UNKNOWN:
      return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    default:
      return "UNKNOWN";
  }
}

}  // namespace rigless::server

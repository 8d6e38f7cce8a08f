#include "server/service_metrics.h"

#include <dirent.h>
#include <sys/resource.h>
#include <unistd.h>

#include <fstream>
#include <sstream>

namespace rigless::server {
namespace {

// The default latency buckets (0.5 ms to 10 s) and longer ones: mesh preparation of a
// large mesh takes tens of seconds, and a whole stream minutes to hours.
std::vector<double> WithLongBuckets(std::vector<double> extra) {
  std::vector<double> bounds = metrics::DefaultLatencyBuckets();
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

std::vector<metrics::CallbackSample> One(double value) { return {{{}, value}}; }

}  // namespace

ServiceMetrics::ServiceMetrics(metrics::Registry* registry, const ModelLabels& model,
                               const MeshCache* cache, const WorkerPool* pool,
                               const PrepareQueue* prepare) {
  requests_ =
      &registry->AddCounter("rigless_requests_total",
                            "RPCs finished, by method and gRPC status code.", {"method", "code"});
  request_seconds_ = &registry->AddHistogram(
      "rigless_request_seconds",
      "End-to-end time of RPCs, by method, from the server's first sight of the call to its "
      "status (a StreamTransfer: the whole stream).",
      {"method"}, WithLongBuckets({30, 60, 300, 900, 3600, 14400}));
  stages_ = &registry->AddHistogram(
      "rigless_stage_seconds",
      "Server time per stage: decode (a frame from the wire, or an upload from Draco), prepare "
      "(proxy, skinning and part codes of a new mesh), encoder, kabsch, decoder, refine, lbs "
      "(per frame), codec (encoding the result).",
      {"stage"}, WithLongBuckets({30, 60, 120, 300, 600}));
  prepare_seconds_ =
      &registry
           ->AddHistogram("rigless_prepare_seconds",
                          "Time a mesh preparation ran on a preparation thread (cancelled and "
                          "failed ones included).",
                          {}, WithLongBuckets({30, 60, 120, 300, 600}))
           .WithLabels({});
  prepare_queue_seconds_ =
      &registry
           ->AddHistogram("rigless_prepare_queue_seconds",
                          "Time a mesh preparation waited for a preparation thread.", {},
                          WithLongBuckets({30, 60, 120, 300, 600}))
           .WithLabels({});
  registry->AddCallbackCounter(
      "rigless_prepare_total",
      "Mesh preparations by how they ended: ok, failed (invalid mesh, over a limit), cancelled "
      "(every caller waiting for it had gone), timed_out (--prepare-timeout), rejected (every "
      "preparation thread busy and --prepare-queue full: RESOURCE_EXHAUSTED).",
      {"result"}, [prepare] {
        const PrepareQueueStats s = prepare->stats();
        return std::vector<metrics::CallbackSample>{
            {{"ok"}, static_cast<double>(s.ok)},
            {{"failed"}, static_cast<double>(s.failed)},
            {{"cancelled"}, static_cast<double>(s.cancelled)},
            {{"timed_out"}, static_cast<double>(s.timed_out)},
            {{"rejected"}, static_cast<double>(s.rejected)}};
      });
  registry->AddCallbackGauge(
      "rigless_prepare_queue_length", "Mesh preparations waiting for a preparation thread.", {},
      [prepare] { return One(static_cast<double>(prepare->stats().queued)); });
  registry->AddCallbackGauge("rigless_prepare_running", "Mesh preparations running now.", {},
                             [prepare] { return One(prepare->stats().running); });

  registry->AddCallbackGauge("process_resident_memory_bytes", "Resident memory size in bytes.", {},
                             [] { return One(ResidentMemoryBytes()); });
  registry->AddCallbackGauge("process_virtual_memory_bytes", "Virtual memory size in bytes.", {},
                             [] { return One(VirtualMemoryBytes()); });
  registry->AddCallbackCounter("process_cpu_seconds_total",
                               "Total user and system CPU time spent in seconds.", {},
                               [] { return One(ProcessCpuSeconds()); });
  registry->AddCallbackGauge("process_open_fds", "Number of open file descriptors.", {},
                             [] { return One(OpenFds()); });
  registry->AddCallbackGauge("process_max_fds", "Maximum number of open file descriptors.", {},
                             [] { return One(MaxFds()); });
  const double start_time = ProcessStartTimeSeconds();
  registry->AddCallbackGauge("process_start_time_seconds",
                             "Start time of the process since unix epoch in seconds.", {},
                             [start_time] { return One(start_time); });
  frames_ = &registry->AddCounter("rigless_frames_total", "Frames transferred.", {}).WithLabels({});
  metrics::Family<metrics::Counter>& lookups = registry->AddCounter(
      "rigless_mesh_lookups_total",
      "Mesh ids asked about by HasMeshes, by whether this replica had them (present/missing): "
      "with affinity routing, missing ids are first sightings.",
      {"result"});
  lookups_present_ = &lookups.WithLabels({"present"});
  lookups_missing_ = &lookups.WithLabels({"missing"});
  queue_ = &registry
                ->AddHistogram("rigless_queue_seconds", "Time work waited for a worker thread.", {},
                               metrics::DefaultLatencyBuckets())
                .WithLabels({});
  streams_ = &registry->AddGauge("rigless_streams_in_flight", "Open StreamTransfer calls.", {})
                  .WithLabels({});
  frames_in_flight_ =
      &registry
           ->AddGauge("rigless_frames_in_flight",
                      "Frames queued or being computed (the autoscaling signal).", {})
           .WithLabels({});
  received_ = &registry
                   ->AddCounter("rigless_received_bytes_total",
                                "Protobuf bytes of request messages received.", {})
                   .WithLabels({});
  sent_ =
      &registry
           ->AddCounter("rigless_sent_bytes_total", "Protobuf bytes of response messages sent.", {})
           .WithLabels({});
  registry
      ->AddGauge("rigless_model_info", "The model this replica serves (value is always 1).",
                 {"version", "weights_sha256", "weights_format"})
      .WithLabels({model.version, model.weights_sha256, model.weights_format})
      .Set(1);

  registry->AddCallbackCounter(
      "rigless_cache_hits_total", "Prepared-mesh lookups answered from the cache.", {}, [cache] {
        return std::vector<metrics::CallbackSample>{{{}, static_cast<double>(cache->stats().hits)}};
      });
  registry->AddCallbackCounter(
      "rigless_cache_misses_total",
      "Prepared-mesh lookups that had to rebuild from the cached upload or found nothing.", {},
      [cache] {
        return std::vector<metrics::CallbackSample>{
            {{}, static_cast<double>(cache->stats().misses)}};
      });
  registry->AddCallbackCounter("rigless_cache_evictions_total",
                               "Cache entries (uploads or prepared meshes) evicted for the budget.",
                               {}, [cache] {
                                 return std::vector<metrics::CallbackSample>{
                                     {{}, static_cast<double>(cache->stats().evictions)}};
                               });
  registry->AddCallbackCounter("rigless_cache_builds_total", "Meshes prepared.", {}, [cache] {
    return std::vector<metrics::CallbackSample>{{{}, static_cast<double>(cache->stats().builds)}};
  });
  registry->AddCallbackGauge("rigless_cache_bytes",
                             "Bytes held by the mesh cache, by kind (upload, prepared).", {"kind"},
                             [cache] {
                               const MeshCacheStats s = cache->stats();
                               return std::vector<metrics::CallbackSample>{
                                   {{"upload"}, static_cast<double>(s.upload_bytes)},
                                   {{"prepared"}, static_cast<double>(s.prepared_bytes)}};
                             });
  registry->AddCallbackGauge("rigless_cache_entries", "Prepared meshes cached, by state.",
                             {"state"}, [cache] {
                               const MeshCacheStats s = cache->stats();
                               return std::vector<metrics::CallbackSample>{
                                   {{"all"}, static_cast<double>(s.prepared_entries)},
                                   {{"pinned"}, static_cast<double>(s.pinned_entries)}};
                             });
  registry->AddCallbackGauge(
      "rigless_worker_queue_length", "Tasks waiting for a worker thread.", {}, [pool] {
        return std::vector<metrics::CallbackSample>{{{}, static_cast<double>(pool->queued())}};
      });
  registry->AddCallbackGauge("rigless_workers_busy", "Worker threads running a task.", {}, [pool] {
    return std::vector<metrics::CallbackSample>{{{}, static_cast<double>(pool->busy())}};
  });
}

void ServiceMetrics::Request(std::string_view method, grpc::StatusCode code, double seconds) {
  requests_->WithLabels({std::string(method), std::string(StatusCodeName(code))}).Increment();
  request_seconds_->WithLabels({std::string(method)}).Observe(seconds);
}

// How it ended is counted by rigless_prepare_total, from the queue's own counters.
void ServiceMetrics::Prepare(PrepareResult, double queue_seconds, double build_seconds) {
  prepare_queue_seconds_->Observe(queue_seconds);
  if (build_seconds >= 0) prepare_seconds_->Observe(build_seconds);
}

void ServiceMetrics::Stage(std::string_view stage, double seconds) {
  stages_->WithLabels({std::string(stage)}).Observe(seconds);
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

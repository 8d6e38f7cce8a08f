// rigless_load: a load generator against a rigless server or proxy (bench/load/run.py,
// tests/deploy): C concurrent workers, each with its own connection, run R streams one
// after the other of F frames of the source clip onto one of N distinct targets (the target
// mesh stretched by 1 % steps, so each has its own mesh id), worker w's stream r on target
// (w + r·C) mod N. Checks that every stream's frames arrive exactly once and in order, and
// reports frames/s, per-frame latency percentiles, bytes per frame down, resumes and the
// replicas that served. `--output part-transforms` runs the transforms stream (docs/service.md)
// instead of the vertex stream; `--target-vertices N` replaces the target file by an upright
// torus of about N vertices (the 100k-vertex comparison of BENCHMARKS.md). Exit 1 on any error
// or lost/duplicated frame.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "cli/cli.h"
#include "core/base/status_macros.h"
#include "tests/testing/test_meshes.h"
#include "tools/rigless/common.h"

namespace rigless::tool {
namespace {

using Clock = std::chrono::steady_clock;

double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const double at = q * (values.size() - 1);
  const size_t lo = static_cast<size_t>(at);
  const size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (values[hi] - values[lo]) * (at - lo);
}

struct LoadFlags {
  int streams = 4;
  int rounds = 2;
  int frames = 60;
  int targets = 8;
  SourceFlags source;
  std::string target = "/usr/share/assimp/models/X/Testwuson.X";
  int target_vertices = 0;  // > 0: an upright torus of about this many vertices instead
  std::string output = "vertices";
  std::string json;
  ConnectionFlags connection;

  LoadFlags() {
    source.source = "/usr/share/assimp/models/X/BCN_Epileptic.X";
    source.clip = "Epileptisch";
    // One frame in flight: latency is then one frame's round trip. Each worker looks like a
    // separate pipeline to a proxy.
    connection.window = 1;
    connection.attempts = 6;
    connection.own_connection = true;
  }
};

absl::Status LoadTest(const LoadFlags& flags) {
  const int streams = flags.streams, rounds = flags.rounds, frames = flags.frames,
            targets = flags.targets;
  SourceFlags source_flags = flags.source;
  source_flags.frames = frames;
  RIGLESS_ASSIGN_OR_RETURN(SourceMotion source, LoadSource(source_flags));
  Mesh target_rest;
  if (flags.target_vertices > 0) {
    target_rest = testing::UprightTorus(flags.target_vertices);
  } else {
    RIGLESS_ASSIGN_OR_RETURN(target_rest, LoadRest(flags.target));
  }
  RIGLESS_ASSIGN_OR_RETURN(MeshRef source_ref, Client::EncodeMesh(source.rest, "load source"));
  std::vector<MeshRef> target_refs;
  for (int t = 0; t < targets; ++t) {
    Mesh stretched = target_rest;
    stretched.vertices.col(1) *= 1.0f + 0.01f * t;
    RIGLESS_ASSIGN_OR_RETURN(MeshRef ref,
                             Client::EncodeMesh(stretched, absl::StrCat("load target ", t)));
    target_refs.push_back(std::move(ref));
  }

  struct WorkerResult {
    std::vector<double> latencies_ms;
    uint64_t frames = 0, resumes = 0, reuploads = 0, out_of_order = 0, streams_done = 0;
    uint64_t bytes_received = 0, skin_bytes = 0;
    std::map<std::string, uint64_t> streams_by_replica;
    std::vector<std::string> errors;
  };
  std::vector<WorkerResult> results(streams);
  const Clock::time_point start = Clock::now();
  std::vector<std::thread> workers;
  for (int w = 0; w < streams; ++w) {
    workers.emplace_back([&, w] {
      WorkerResult& r = results[w];
      absl::StatusOr<Connection> connection = Connect(flags.connection);
      if (!connection.ok()) {
        r.errors.push_back(std::string(connection.status().message()));
        return;
      }
      for (int round = 0; round < rounds; ++round) {
        // Concurrent workers on different targets at any moment (as many as there are).
        const MeshRef& target = target_refs[(w + round * streams) % targets];
        std::vector<Clock::time_point> sent(frames);
        absl::Mutex sent_mutex;
        uint64_t expected = 0;
        StreamStats stats;
        v1::TransferOptions options;
        options.set_output(flags.output == "part-transforms" ? v1::FRAME_OUTPUT_PART_TRANSFORMS
                                                             : v1::FRAME_OUTPUT_VERTICES);
        absl::Status status = connection->client->Stream(
            source_ref, target,
            {static_cast<uint64_t>(frames),
             [&](uint64_t i) -> absl::StatusOr<Vertices> {
               absl::MutexLock lock(&sent_mutex);
               sent[i] = Clock::now();
               return source.frames[i];
             }},
            options,
            [&](uint64_t i, Vertices) {
              Clock::time_point at;
              {
                absl::MutexLock lock(&sent_mutex);
                at = sent[i];
              }
              r.latencies_ms.push_back(
                  std::chrono::duration<double, std::milli>(Clock::now() - at).count());
              if (i != expected) ++r.out_of_order;
              expected = i + 1;
              ++r.frames;
              return absl::OkStatus();
            },
            &stats);
        if (!status.ok()) {
          r.errors.push_back(std::string(status.message()));
          continue;
        }
        if (expected != static_cast<uint64_t>(frames)) ++r.out_of_order;
        r.resumes += stats.resumes;
        r.reuploads += stats.reuploads;
        r.bytes_received += stats.bytes_received;
        r.skin_bytes += stats.skin_bytes;
        ++r.streams_done;
        for (const std::string& replica : stats.replicas) ++r.streams_by_replica[replica];
      }
    });
  }
  for (std::thread& t : workers) t.join();
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();

  WorkerResult total;
  for (const WorkerResult& r : results) {
    total.latencies_ms.insert(total.latencies_ms.end(), r.latencies_ms.begin(),
                              r.latencies_ms.end());
    total.frames += r.frames;
    total.resumes += r.resumes;
    total.reuploads += r.reuploads;
    total.bytes_received += r.bytes_received;
    total.skin_bytes += r.skin_bytes;
    total.out_of_order += r.out_of_order;
    total.streams_done += r.streams_done;
    for (const auto& [replica, n] : r.streams_by_replica) total.streams_by_replica[replica] += n;
    total.errors.insert(total.errors.end(), r.errors.begin(), r.errors.end());
  }
  const double p50 = Percentile(total.latencies_ms, 0.5), p90 = Percentile(total.latencies_ms, 0.9),
               p99 = Percentile(total.latencies_ms, 0.99);
  const double bytes_per_frame =
      total.frames > 0 ? static_cast<double>(total.bytes_received) / total.frames : 0;
  const double skin_per_stream =
      total.streams_done > 0 ? static_cast<double>(total.skin_bytes) / total.streams_done : 0;
  std::printf(
      "load: %d streams x %d rounds x %d frames, %d targets of %d vertices, %s: %llu frames in "
      "%.2f s = %.1f frames/s; latency p50 %.1f ms, p90 %.1f ms, p99 %.1f ms; %.0f bytes/frame "
      "down (+ %.0f skin bytes per stream); %llu resumes, %llu re-uploads, %llu "
      "out-of-order/lost, %zu errors\n",
      streams, rounds, frames, targets, target_rest.num_vertices(), flags.output.c_str(),
      static_cast<unsigned long long>(total.frames), seconds, total.frames / seconds, p50, p90, p99,
      bytes_per_frame, skin_per_stream, static_cast<unsigned long long>(total.resumes),
      static_cast<unsigned long long>(total.reuploads),
      static_cast<unsigned long long>(total.out_of_order), total.errors.size());
  for (const auto& [replica, n] : total.streams_by_replica) {
    std::printf("  replica %s: %llu stream calls\n", replica.c_str(),
                static_cast<unsigned long long>(n));
  }
  for (const std::string& e : total.errors) std::printf("  error: %s\n", e.c_str());
  if (!flags.json.empty()) {
    std::ofstream out(flags.json);
    out << "{\"streams\":" << streams << ",\"rounds\":" << rounds
        << ",\"frames_per_stream\":" << frames << ",\"targets\":" << targets
        << ",\"target_vertices\":" << target_rest.num_vertices() << ",\"output\":\"" << flags.output
        << "\",\"bytes_per_frame\":" << bytes_per_frame
        << ",\"skin_bytes_per_stream\":" << skin_per_stream << ",\"frames\":" << total.frames
        << ",\"seconds\":" << seconds << ",\"frames_per_second\":" << total.frames / seconds
        << ",\"latency_ms\":{\"p50\":" << p50 << ",\"p90\":" << p90 << ",\"p99\":" << p99
        << "},\"resumes\":" << total.resumes << ",\"reuploads\":" << total.reuploads
        << ",\"out_of_order\":" << total.out_of_order << ",\"errors\":" << total.errors.size()
        << ",\"streams_by_replica\":{";
    bool first = true;
    for (const auto& [replica, n] : total.streams_by_replica) {
      out << (first ? "" : ",") << "\"" << replica << "\":" << n;
      first = false;
    }
    out << "}}\n";
  }
  if (!total.errors.empty() || total.out_of_order > 0) {
    return absl::InternalError(absl::StrCat(total.errors.size(), " errors, ", total.out_of_order,
                                            " streams with lost or out-of-order frames"));
  }
  return absl::OkStatus();
}

int Main(int argc, char** argv) {
  LoadFlags flags;
  CLI::App app(
      "Concurrent streams over many targets against a rigless server or proxy: frames/s, "
      "per-frame latency percentiles, resumes, the replicas that served. Defaults: source "
      "BCN_Epileptic.X 'Epileptisch', target Testwuson.X (assimp-testmodels).",
      "rigless_load");
  AddConnectionFlags(app, &flags.connection, /*model=*/false);
  app.get_option("--server")->required();
  app.add_option("--streams", flags.streams, "concurrent workers, each with its own connection")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_option("--rounds", flags.rounds, "streams each worker runs one after the other")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--frames", flags.frames, "frames per stream")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--targets", flags.targets, "distinct target meshes")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  app.add_option("--window", flags.connection.window,
                 "frames in flight per stream (1: latency is one frame's round trip)")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  app.add_option("--attempts", flags.connection.attempts,
                 "attempts per call or broken stream (backoff from 50 ms, doubling, at most 2 s)")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  CLI::Option* source =
      app.add_option("--source", flags.source.source, "the animated source")->capture_default_str();
  CLI::Option* clip = app.add_option("--clip", flags.source.clip,
                                     "its clip (default with "
                                     "another --source: its first)")
                          ->capture_default_str();
  app.add_option("--target", flags.target, "the target mesh")->capture_default_str();
  app.add_option("--target-vertices", flags.target_vertices,
                 "instead of --target: an upright torus of about this many vertices")
      ->check(CLI::Range(100, 5'000'000));
  app.add_option("--output", flags.output,
                 "what result frames carry: vertices, or part-transforms (the transforms stream)")
      ->capture_default_str()
      ->check(CLI::IsMember({"vertices", "part-transforms"}));
  app.add_option("--json", flags.json, "also write the summary as JSON");
  if (std::optional<int> exit = cli::Parse(app, argc, argv)) return *exit;
  if (source->count() > 0 && clip->count() == 0) flags.source.clip.clear();
  return cli::Finish("rigless_load", LoadTest(flags));
}

}  // namespace
}  // namespace rigless::tool

int main(int argc, char** argv) { return rigless::tool::Main(argc, argv); }

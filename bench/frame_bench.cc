// Single-thread per-frame benchmark of Retargeter::RetargetFrame, stage by stage, plus
// prepare time, wire coding and an sgemm reference. Prints one JSON object per line.
//
//   rigless_frame_bench --weights W [--source-faces 1500,5000] [--target-vertices 10000,100000]
//                       [--frames 15] [--gemm] [--wire] [--dump DIR]
//                       [--source-mesh F [--clip NAME]] [--target-mesh F]
//                       [--prepare-runs N] [--prepare-only]
//
// Meshes are procedural (tests/testing/test_meshes.h): the source is StickFigure(4)
// (~50k faces) run on a proxy of the requested face budget; targets are tori of about
// the requested vertex count (PrepareMesh gives them their own proxy). Medians,
// min and max of --frames timed frames after one warm-up; everything on one thread.
// Prepare rows: every mesh is prepared --prepare-runs times (default 1), each stage
// timed by PrepareMesh itself (PrepareTimings); the row has the median, min and max
// of each stage over the runs. --prepare-only: prepare rows only, no frames.
// --clip NAME (with a character --source-mesh): the frames are that clip at 30 fps
// instead of the procedural bend. --wire prints, per direction (upload = source frames,
// download = the transferred target frames), bytes/vertex/frame and max error/height for
// the codings of "codings" below: bits 8..16, 16 bits without linear prediction (the
// coding before FrameCoding.step), and the step of max_error_of_height 1e-4 (the server's
// default output coding) with and without linear prediction.
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "cli/cli.h"
#include "core/codec/draco_codec.h"
#include "core/codec/frame_codec.h"
#include "core/io/character.h"
#include "core/io/mesh_io.h"
#include "core/model/network.h"
#include "core/retarget/retargeter.h"
#include "core/simd/simd_kernels.h"
#include "tests/testing/test_meshes.h"

namespace {

// A rest mesh from an OBJ/PLY/OFF/STL file, or a character file (glTF, .x, FBX, ...).
absl::StatusOr<rigless::Mesh> LoadAnyMesh(const std::string& path) {
  auto m = rigless::ReadMesh(path);
  if (m.ok()) return m;
  auto c = rigless::LoadCharacter(path);
  if (!c.ok()) return c.status();
  return std::move(c->rest);
}

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}
// CPU seconds of the calling thread: on a loaded machine, what one core spent,
// where the wall clock also counts the time other processes had the core.
double ThreadCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

struct Stats {
  double median = 0, min = 0, max = 0, q1 = 0, q3 = 0;
};
Stats Summarise(std::vector<double> v) {
  Stats s;
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  const auto at = [&](double f) { return v[static_cast<size_t>(std::lround(f * (v.size() - 1)))]; };
  s.median = v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  s.min = v.front();
  s.max = v.back();
  s.q1 = at(0.25);
  s.q3 = at(0.75);
  return s;
}
std::string Json(const Stats& s, double scale = 1e3) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "{\"median\": %.4f, \"min\": %.4f, \"max\": %.4f, \"q1\": %.4f, \"q3\": %.4f}",
                s.median * scale, s.min * scale, s.max * scale, s.q1 * scale, s.q3 * scale);
  return buf;
}

// The "prepare" row of `runs` PrepareMesh calls of one mesh (stages in ms, median
// [min, max] over the runs, and the thread CPU time of the whole call as
// "total_cpu"); the first call's result is returned in `kept`.
// `budget` is the --source-faces entry (0 = the model's own).
std::string PrepareRow(const rigless::Retargeter& retargeter, int budget, const rigless::Mesh& mesh,
                       const char* role, int runs,
                       std::shared_ptr<const rigless::PreparedMesh>& kept) {
  std::vector<double> total, cpu, validate, proxy, features, predictor, rest_encode, weights,
      fitting;
  for (int r = 0; r < runs; ++r) {
    rigless::PrepareTimings pt;
    const auto t0 = Clock::now();
    const double c0 = ThreadCpuSeconds();
    auto prepared = retargeter.PrepareMesh(mesh, role, {}, &pt);
    cpu.push_back(ThreadCpuSeconds() - c0);
    total.push_back(Since(t0));
    if (!prepared.ok()) {
      std::fprintf(stderr, "error: %s\n", prepared.status().ToString().c_str());
      std::exit(1);
    }
    if (r == 0) kept = *std::move(prepared);
    validate.push_back(pt.validate);
    proxy.push_back(pt.proxy);
    features.push_back(pt.features);
    predictor.push_back(pt.predictor);
    rest_encode.push_back(pt.rest_encode);
    weights.push_back(pt.weights);
    fitting.push_back(pt.fitting);
  }
  const rigless::Proxy& p = kept->proxy;
  char head[512];
  std::snprintf(head, sizeof head,
                "{\"kind\": \"prepare\", \"mesh\": \"%s\", \"source_faces_budget\": %d, "
                "\"vertices\": %d, \"faces\": %d, \"proxy_vertices\": %d, \"proxy_faces\": %d, "
                "\"runs\": %d, \"total_ms\": %.2f, \"proxy_ms\": %.2f, \"predictor_ms\": %.2f, "
                "\"rest_encode_ms\": %.2f, ",
                role, budget, mesh.num_vertices(), mesh.num_faces(), p.mesh.num_vertices(),
                p.mesh.num_faces(), runs, Summarise(total).median * 1e3,
                Summarise(proxy).median * 1e3, Summarise(predictor).median * 1e3,
                Summarise(rest_encode).median * 1e3);
  return std::string(head) + "\"ms\": {\"total\": " + Json(Summarise(total)) +
         ", \"total_cpu\": " + Json(Summarise(cpu)) +
         ", \"validate\": " + Json(Summarise(validate)) + ", \"proxy\": " + Json(Summarise(proxy)) +
         ", \"features\": " + Json(Summarise(features)) +
         ", \"predictor\": " + Json(Summarise(predictor)) +
         ", \"rest_encode\": " + Json(Summarise(rest_encode)) +
         ", \"weights\": " + Json(Summarise(weights)) +
         ", \"fitting\": " + Json(Summarise(fitting)) + "}}";
}

// Frame f of a waist bend animation of `mesh`.
rigless::Vertices Frame(const rigless::Mesh& mesh, int f) {
  return rigless::testing::BendUpperHalf(mesh, 0.6f * std::sin(0.15f * static_cast<float>(f)));
}

double Height(const rigless::Vertices& v) { return v.col(1).maxCoeff() - v.col(1).minCoeff(); }

void Die(const absl::Status& s) {
  std::fprintf(stderr, "error: %s\n", s.ToString().c_str());
  std::exit(1);
}

struct Flags {
  std::string weights;
  std::vector<int> source_faces = {1500, 5000};
  std::vector<int> target_vertices = {10000, 100000};
  int frames = 15;
  int prepare_runs = 1;
  bool gemm = false;
  bool wire = false;
  bool prepare_only = false;
  std::string dump;
  std::string source_path;
  std::string target_path;
  std::string clip_name;
};

void PrintLine(const std::string& json) {
  std::printf("%s\n", json.c_str());
  std::fflush(stdout);
}

// Single-core sgemm reference through the kernels the network runs (simd_kernels.h): a
// plain Linear (zero bias) of a large square matrix, float32.
void GemmRow(const char* kernels) {
  const int n = 1024;
  const rigless::RowMatrixXf a = rigless::RowMatrixXf::Random(n, n);
  const rigless::RowMatrixXf b = rigless::RowMatrixXf::Random(n, n);
  const std::vector<float> zero(n, 0.0f);
  rigless::RowMatrixXf c(n, n);
  const rigless::simd::DenseArgs args{{a.data(), n, n, n}, b.data(), zero.data(), nullptr, nullptr,
                                      {c.data(), n, n, n}};
  rigless::simd::ActiveKernels().dense(args);
  std::vector<double> t;
  for (int r = 0; r < 9; ++r) {
    const auto s = Clock::now();
    rigless::simd::ActiveKernels().dense(args);
    t.push_back(Since(s));
  }
  const Stats st = Summarise(t);
  const double gf = 2.0 * n * n * n * 1e-9;
  std::printf(
      "{\"kind\": \"gemm\", \"kernels\": \"%s\", \"n\": %d, \"gflops_median\": %.2f, "
      "\"gflops_best\": %.2f, \"checksum\": %.3f}\n",
      kernels, n, gf / st.median, gf / st.min, static_cast<double>(c(0, 0)));
  std::fflush(stdout);
}

// The source motion: its rest mesh and frame f of it (a clip at 30 fps, held at its end, or
// the bend of the stick figure).
struct SourceMotion {
  rigless::Mesh rest;
  std::function<rigless::Vertices(int)> frame;
};

SourceMotion LoadSourceMotion(const Flags& flags) {
  SourceMotion motion;
  motion.rest = rigless::testing::StickFigure(4);
  if (!flags.source_path.empty()) {
    auto m = LoadAnyMesh(flags.source_path);
    if (!m.ok()) Die(m.status());
    motion.rest = *std::move(m);
  }
  motion.frame = [rest = motion.rest](int f) { return Frame(rest, f); };
  std::shared_ptr<rigless::Character> character;
  if (!flags.clip_name.empty()) {
    auto c = rigless::LoadCharacter(flags.source_path);
    if (!c.ok()) Die(c.status());
    character = std::make_shared<rigless::Character>(*std::move(c));
    const int clip = rigless::FindClip(*character, flags.clip_name);
    if (clip < 0)
      Die(absl::NotFoundError("no clip " + flags.clip_name + " in " + flags.source_path));
    const rigless::AnimationClip& ac = character->clips[clip];
    motion.frame = [character, clip, start = ac.start_s, duration = ac.duration_s](int f) {
      return rigless::PoseAtTime(*character, clip, start + std::min(f / 30.0, duration));
    };
    motion.rest = character->rest;
  }
  return motion;
}

// The timed frames of one source/target pair: prints the "frame" row; returns the results
// (every frame, warm-up included) when `keep` (for the wire rows).
std::vector<rigless::Vertices> FrameRows(const Flags& flags, const char* kernels,
                                         const rigless::PoseTransferNetwork& net,
                                         const rigless::Retargeter& retargeter, int sf,
                                         const SourceMotion& source,
                                         const rigless::PreparedMesh& src,
                                         const rigless::Mesh& target_mesh,
                                         const rigless::PreparedMesh& target, bool keep) {
  const int frames = flags.frames;
  const int proxy_v = src.proxy.mesh.num_vertices(), proxy_f = src.proxy.mesh.num_faces();
  std::vector<double> feat, enc, kab, dec, lbs, total;
  std::vector<rigless::Vertices> outputs;
  for (int f = 0; f <= frames; ++f) {
    const rigless::Vertices posed = source.frame(f);
    rigless::FrameTimings tt;
    auto t0 = Clock::now();
    auto out = retargeter.RetargetFrame(src, posed, target, {}, &tt);
    const double wall = Since(t0);
    if (!out.ok()) Die(out.status());
    if (keep) outputs.push_back(*std::move(out));
    if (f == 0) continue;  // warm-up
    feat.push_back(tt.features);
    enc.push_back(tt.encoder);
    kab.push_back(tt.kabsch);
    dec.push_back(tt.decoder);
    lbs.push_back(tt.lbs);
    total.push_back(wall);
  }
  const Stats e = Summarise(enc);
  const double flops =
      rigless::EncoderFlops(net.config(), proxy_v, src.proxy_rest.graph.num_edges());
  std::printf(
      "{\"kind\": \"frame\", \"kernels\": \"%s\", \"source_faces_budget\": %d, "
      "\"source_proxy_vertices\": %d, "
      "\"source_proxy_faces\": %d, \"source_vertices\": %d, \"target_vertices\": %d, "
      "\"frames\": %d, \"ms\": {\"features\": %s, \"encoder\": %s, \"kabsch\": %s, "
      "\"decoder\": %s, \"lbs\": %s, \"total\": %s}, \"encoder_gflop\": %.4f, "
      "\"encoder_gflops\": %.2f}\n",
      kernels, sf, proxy_v, proxy_f, source.rest.num_vertices(), target_mesh.num_vertices(), frames,
      Json(Summarise(feat)).c_str(), Json(e).c_str(), Json(Summarise(kab)).c_str(),
      Json(Summarise(dec)).c_str(), Json(Summarise(lbs)).c_str(), Json(Summarise(total)).c_str(),
      flops * 1e-9, flops * 1e-9 / e.median);
  std::fflush(stdout);

  return outputs;
}

// Bytes per vertex and error of every frame coding, both directions (upload = source frames,
// download = the transferred target frames).
void WireRows(const Flags& flags, int sf, const SourceMotion& source,
              const rigless::Mesh& target_mesh, const std::vector<rigless::Vertices>& outputs) {
  const int frames = flags.frames;
  // Wire: upload = source frames, download = target frames, per bit depth.
  struct Dir {
    const char* name;
    const rigless::Vertices rest;
    std::vector<rigless::Vertices> frames;
  };
  std::vector<rigless::Vertices> up;
  for (int f = 0; f <= frames; ++f) up.push_back(source.frame(f));
  const Dir dirs[] = {{"upload", source.rest.vertices, up},
                      {"download", target_mesh.vertices, outputs}};
  for (const Dir& d : dirs) {
    const rigless::QuantizationBox box = rigless::BoxAround(d.rest);
    const double height = Height(d.rest);
    struct Coding {
      std::string name;
      rigless::FrameCodecOptions options;
    };
    std::vector<Coding> codings;
    for (int bits : {8, 10, 12, 14, 16}) {
      codings.push_back({"bits" + std::to_string(bits), {.bits = bits}});
    }
    codings.push_back({"bits16_delta_only", {.bits = 16, .linear = false}});
    const double step = rigless::StepForMaxError(1e-4 * height, box);
    codings.push_back({"max_error_1e-4", {.step = step}});
    codings.push_back({"max_error_1e-4_delta_only", {.step = step, .linear = false}});
    for (const Coding& coding : codings) {
      const rigless::FrameCodecOptions& fo = coding.options;
      auto encoder = rigless::FrameEncoder::Create(box, fo);
      auto decoder = rigless::FrameDecoder::Create(box, fo);
      if (!encoder.ok() || !decoder.ok()) Die(absl::InternalError("codec create failed"));
      std::vector<double> bpv, enc_t, dec_t;
      double key_bpv = 0, max_err = 0;
      int linear_frames = 0;
      for (size_t f = 0; f < d.frames.size(); ++f) {
        auto t0 = Clock::now();
        auto ef = encoder->Encode(d.frames[f]);
        const double te = Since(t0);
        if (!ef.ok()) Die(ef.status());
        t0 = Clock::now();
        auto dv = decoder->Decode(*ef);
        const double td = Since(t0);
        if (!dv.ok()) Die(dv.status());
        max_err = std::max(max_err, static_cast<double>((*dv - d.frames[f]).cwiseAbs().maxCoeff()));
        const double b = static_cast<double>(ef->bytes.size()) / d.frames[f].rows();
        linear_frames += ef->encoding == rigless::FrameEncoding::kQuantizedLinear;
        if (f == 0) {
          key_bpv = b;
        } else {
          bpv.push_back(b);
          enc_t.push_back(te);
          dec_t.push_back(td);
        }
      }
      const Stats s = Summarise(bpv);
      // bits is 0 for step codings; the mean is what a stream averages to.
      double mean = 0;
      for (double b : bpv) mean += b;
      mean /= std::max<size_t>(1, bpv.size());
      std::printf(
          "{\"kind\": \"wire\", \"direction\": \"%s\", \"source_faces_budget\": %d, "
          "\"motion\": \"%s\", \"vertices\": %d, \"coding\": \"%s\", \"bits\": %d, "
          "\"step\": %.6g, \"linear\": %s, \"linear_frames\": %d, \"frames\": %zu, "
          "\"key_bytes_per_vertex\": %.3f, \"delta_bytes_per_vertex\": %s, "
          "\"mean_bytes_per_vertex\": %.3f, \"raw_bytes_per_vertex\": 12, "
          "\"max_error_over_height\": %.3g, \"encode_ms\": %s, \"decode_ms\": %s}\n",
          d.name, sf, flags.clip_name.empty() ? "bend" : flags.clip_name.c_str(),
          static_cast<int>(d.rest.rows()), coding.name.c_str(), fo.step > 0 ? 0 : fo.bits, fo.step,
          fo.linear ? "true" : "false", linear_frames, d.frames.size() - 1, key_bpv,
          Json(s, 1.0).c_str(), mean, max_err / height, Json(Summarise(enc_t)).c_str(),
          Json(Summarise(dec_t)).c_str());
      std::fflush(stdout);
    }
  }
}

// Draco upload of the rest meshes vs raw float32 + int32 faces.
void DracoRows(const rigless::Mesh& source_mesh, const rigless::Mesh& m) {
  for (const rigless::Mesh* mesh : {static_cast<const rigless::Mesh*>(&source_mesh), &m}) {
    auto start = Clock::now();
    auto bytes = rigless::EncodeDraco(*mesh);
    const double te = Since(start);
    if (!bytes.ok()) Die(bytes.status());
    const double raw = 12.0 * mesh->num_vertices() + 12.0 * mesh->num_faces();
    std::printf(
        "{\"kind\": \"draco\", \"mesh\": \"%s\", \"vertices\": %d, \"faces\": %d, "
        "\"draco_bytes\": %zu, \"raw_bytes\": %.0f, \"ratio\": %.2f, \"encode_ms\": %.2f}\n",
        mesh == &source_mesh ? "source" : "target", mesh->num_vertices(), mesh->num_faces(),
        bytes->size(), raw, raw / bytes->size(), te * 1e3);
    std::fflush(stdout);
  }
}

}  // namespace

int main(int argc, char** argv) {
  Flags flags;
  CLI::App app(
      "Single-thread per-frame benchmark of Retargeter::RetargetFrame, stage by stage, plus "
      "prepare "
      "time, wire coding and an sgemm reference; one JSON object per line.",
      "rigless_frame_bench");
  app.add_option("--weights", flags.weights, "the model (safetensors)")->required();
  app.add_option("--source-faces", flags.source_faces, "proxy face budgets of the source")
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--target-vertices", flags.target_vertices, "vertex counts of the targets")
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--frames", flags.frames, "timed frames after one warm-up")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_flag("--gemm", flags.gemm, "also the sgemm reference");
  app.add_flag("--wire", flags.wire, "also bytes and error of the frame codings");
  app.add_option("--dump", flags.dump, "write the meshes and frames into DIR");
  app.add_option("--source-mesh", flags.source_path, "a source file instead of the stick figure");
  app.add_option("--clip", flags.clip_name, "with a character --source-mesh: its clip at 30 fps");
  app.add_option("--target-mesh", flags.target_path, "a target file instead of the tori");
  app.add_option("--prepare-runs", flags.prepare_runs, "preparations of every mesh")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_flag("--prepare-only", flags.prepare_only, "prepare rows only, no frames");
  if (std::optional<int> exit = rigless::cli::Parse(app, argc, argv)) return *exit;
  Eigen::setNbThreads(1);

  const char* kernels = rigless::simd::ActiveKernels().isa;
  if (flags.gemm) GemmRow(kernels);

  auto loaded = rigless::PoseTransferNetwork::Load(flags.weights);
  if (!loaded.ok()) Die(loaded.status());
  auto net = std::make_shared<const rigless::PoseTransferNetwork>(*std::move(loaded));
  const SourceMotion source = LoadSourceMotion(flags);
  rigless::Mesh target_file;
  if (!flags.target_path.empty()) {
    auto m = LoadAnyMesh(flags.target_path);
    if (!m.ok()) Die(m.status());
    target_file = *std::move(m);
    flags.target_vertices = {-1};  // -1: the file
  }

  // Per source budget (0: the model's own, RetargeterOptions::proxy_max_faces): the source
  // prepared once, then every target size prepared and timed.
  bool wire = flags.wire;
  for (int sf : flags.source_faces) {
    rigless::RetargeterOptions ro;
    ro.proxy_max_faces = sf;
    auto retargeter = rigless::Retargeter::Create(net, ro);
    if (!retargeter.ok()) Die(retargeter.status());
    std::shared_ptr<const rigless::PreparedMesh> prepared_source;
    PrintLine(
        PrepareRow(**retargeter, sf, source.rest, "source", flags.prepare_runs, prepared_source));
    const rigless::PreparedMesh& src = *prepared_source;
    if (!flags.dump.empty()) {
      std::filesystem::create_directories(flags.dump);
      rigless::Mesh posed = src.proxy.mesh;
      const rigless::Vertices frame = source.frame(3);
      for (int i = 0; i < posed.num_vertices(); ++i)
        posed.vertices.row(i) = frame.row(src.proxy.source_vertex[i]);
      const std::string p = flags.dump + "/source_proxy_" + std::to_string(sf);
      (void)rigless::WriteMesh(p + "_rest.obj", src.proxy.mesh);
      (void)rigless::WriteMesh(p + "_posed.obj", posed);
    }
    for (int tv : flags.target_vertices) {
      const rigless::Mesh target_mesh = tv < 0 ? target_file : rigless::testing::UprightTorus(tv);
      std::shared_ptr<const rigless::PreparedMesh> target;
      PrintLine(PrepareRow(**retargeter, sf, target_mesh, "target", flags.prepare_runs, target));
      if (flags.prepare_only) continue;
      if (!flags.dump.empty() && tv == flags.target_vertices.front()) {
        (void)rigless::WriteMesh(flags.dump + "/target_proxy_" + std::to_string(sf) + ".obj",
                                 target->proxy.mesh);
      }
      const std::vector<rigless::Vertices> outputs = FrameRows(
          flags, kernels, *net, **retargeter, sf, source, src, target_mesh, *target, wire);
      if (!wire) continue;
      WireRows(flags, sf, source, target_mesh, outputs);
      wire = false;  // once is enough (the first size pair)
    }
  }

  if (!flags.prepare_only) {
    for (int tv : flags.target_vertices) {
      DracoRows(source.rest, tv < 0 ? target_file : rigless::testing::UprightTorus(tv));
    }
  }
  return 0;
}

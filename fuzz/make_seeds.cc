// rigless_fuzz_seeds: fills the seed corpora of the fuzz targets (one folder per target)
// from the real shared assets, generated at run time and never committed.
//
//   rigless_fuzz_seeds --out build/fuzz/corpus --repo . [--shared DIR] [--synthetic-only]
//
// --shared defaults to $RIGLESS_SHARED, else <repo>/../shared. Without the shared assets
// it warns and writes only synthetic seeds (small meshes and frames made here), except
// under CI=true, where missing assets are an error (exit 1). Seeds:
//   draco      real rest meshes (LoadCharacter) Draco-encoded by EncodeDraco with several
//              options (what clients upload)
//   weights    models/tiny and models/default model.safetensors of the repository
//   mesh       evaluation OBJ meshes as they are, and one re-written as PLY, OFF, STL
//   character  glTF/GLB assets as they are (with the format byte of fuzz_util.h), and a
//              BVH clip cut to a few frames
//   bvh        real BVH files cut to a few frames (the header's Frames: adjusted)
//   frame      real posed frames coded by FrameEncoder (several codings)
//   proto      serialized real requests: a StreamTransfer (header + frames), an UploadMesh
//              (header + chunks of real Draco bytes), a Transfer
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "cli/cli.h"
#include "core/codec/content_hash.h"
#include "core/codec/draco_codec.h"
#include "core/codec/frame_codec.h"
#include "core/io/character.h"
#include "core/io/mesh_io.h"
#include "fuzz/fuzz_util.h"
#include "rigless/v1/rigless.pb.h"
#include "wire/wire.h"

namespace {

namespace fs = std::filesystem;
namespace v1 = rigless::v1;
using rigless::Mesh;
using rigless::Vertices;
using rigless::fuzz::AppendF32;
using rigless::fuzz::AppendU32;
using rigless::fuzz::AppendU8;
using rigless::fuzz::WriteFramed;

// Seeds above these sizes would only slow the fuzzers (scripts/fuzz's -max_len).
constexpr size_t kMaxCharacterSeed = 320 * 1024;
constexpr size_t kMaxMeshSeed = 64 * 1024;
constexpr int kMaxFrameSeedVertices = 6000;

fs::path out_root;
std::map<std::string, int> counts;

void Write(const std::string& target, const std::string& name, std::string_view bytes) {
  const fs::path dir = out_root / target;
  fs::create_directories(dir);
  std::ofstream out(dir / name, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out.good()) {
    std::fprintf(stderr, "rigless_fuzz_seeds: cannot write %s\n", (dir / name).c_str());
    std::exit(1);
  }
  ++counts[target];
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

std::string Prefixed(uint8_t first, std::string_view rest) {
  std::string out(1, static_cast<char>(first));
  out.append(rest);
  return out;
}

template <size_t N>
uint8_t IndexOf(const char* const (&list)[N], std::string_view value) {
  for (size_t i = 0; i < N; ++i) {
    if (value == list[i]) return static_cast<uint8_t>(i);
  }
  std::fprintf(stderr, "rigless_fuzz_seeds: no format '%s'\n", std::string(value).c_str());
  std::exit(1);
}

// ---- synthetic geometry ---------------------------------------------------------------

// A closed grid-sphere with `rings` x `segments` quads (two triangles each) plus poles.
Mesh Sphere(int rings, int segments) {
  Mesh m;
  const int n = 2 + (rings - 1) * segments;
  m.vertices.resize(n, 3);
  m.vertices.row(0) << 0, 1, 0;
  m.vertices.row(n - 1) << 0, -1, 0;
  for (int r = 1; r < rings; ++r) {
    const float theta = 3.14159265f * r / rings;
    for (int s = 0; s < segments; ++s) {
      const float phi = 2 * 3.14159265f * s / segments;
      m.vertices.row(1 + (r - 1) * segments + s) << std::sin(theta) * std::cos(phi),
          std::cos(theta), std::sin(theta) * std::sin(phi);
    }
  }
  std::vector<int> f;
  auto at = [&](int r, int s) { return 1 + (r - 1) * segments + (s % segments); };
  for (int s = 0; s < segments; ++s) {
    f.insert(f.end(), {0, at(1, s + 1), at(1, s)});
    f.insert(f.end(), {n - 1, at(rings - 1, s), at(rings - 1, s + 1)});
    for (int r = 1; r + 1 < rings; ++r) {
      f.insert(f.end(), {at(r, s), at(r, s + 1), at(r + 1, s)});
      f.insert(f.end(), {at(r, s + 1), at(r + 1, s + 1), at(r + 1, s)});
    }
  }
  m.faces.resize(static_cast<int>(f.size() / 3), 3);
  for (size_t i = 0; i < f.size(); ++i)
    m.faces(static_cast<int>(i / 3), static_cast<int>(i % 3)) = f[i];
  return m;
}

// A wave travelling over the sphere: frames of a "moving" mesh.
std::vector<Vertices> Wave(const Mesh& rest, int frames) {
  std::vector<Vertices> out;
  for (int t = 0; t < frames; ++t) {
    Vertices v = rest.vertices;
    for (int i = 0; i < v.rows(); ++i) v(i, 0) += 0.1f * std::sin(3 * v(i, 1) + 0.5f * t);
    out.push_back(std::move(v));
  }
  return out;
}

// ---- per-target writers ---------------------------------------------------------------

void DracoSeeds(const std::string& stem, const Mesh& mesh) {
  struct Variant {
    const char* name;
    rigless::DracoOptions options;
  };
  const Variant variants[] = {
      {"default", {}},
      {"q11-l10", {.position_quantization_bits = 11, .compression_level = 10}},
      {"lossless", {.position_quantization_bits = 0, .compression_level = 0}},
      {"edgebreaker", {.method = rigless::DracoMethod::kEdgebreaker}},
  };
  for (const Variant& v : variants) {
    absl::StatusOr<std::string> bytes = rigless::EncodeDraco(mesh, v.options);
    if (bytes.ok()) Write("draco", absl::StrCat(stem, "-", v.name, ".drc"), *bytes);
  }
}

// The frame fuzzer's layout (frame_fuzzer.cc) of one coded stream.
void FrameSeeds(const std::string& stem, const Mesh& rest, const std::vector<Vertices>& frames) {
  if (rest.num_vertices() > kMaxFrameSeedVertices || frames.empty()) return;
  const rigless::QuantizationBox box = rigless::BoxAround(rest.vertices);
  struct Coding {
    const char* name;
    rigless::FrameCodecOptions options;
  };
  const Coding codings[] = {
      {"b16-delta-deflate", {}},
      {"b12-delta", {.bits = 12, .delta = true, .deflate = false}},
      {"b24-key-deflate", {.bits = 24, .delta = false, .deflate = true}},
      {"b8-key", {.bits = 8, .delta = false, .deflate = false}},
      {"step-delta-deflate", {.step = 1e-3}},
      {"b16-delta-no-linear", {.linear = false}},
      {"step-linear", {.step = 2e-4, .deflate = false}},
  };
  for (const Coding& c : codings) {
    absl::StatusOr<rigless::FrameEncoder> encoder = rigless::FrameEncoder::Create(box, c.options);
    if (!encoder.ok()) continue;
    std::string seed;
    AppendU8(seed,
             rigless::fuzz::FrameOptionsByte(c.options.bits, c.options.linear, c.options.step > 0));
    if (c.options.step > 0) AppendF32(seed, static_cast<float>(c.options.step));
    for (int a = 0; a < 3; ++a) AppendF32(seed, box.min[a]);
    for (int a = 0; a < 3; ++a) AppendF32(seed, box.max[a]);
    for (const Vertices& f : frames) {
      absl::StatusOr<rigless::EncodedFrame> e = encoder->Encode(f);
      if (!e.ok()) break;
      AppendU8(seed, static_cast<uint8_t>(static_cast<int>(e->encoding) | (e->deflated ? 8 : 0)));
      AppendU32(seed, static_cast<uint32_t>(e->vertex_count));
      WriteFramed(seed, e->bytes);
    }
    Write("frame", absl::StrCat(stem, "-", c.name), seed);
  }
  // A raw frame (a pose outside the box) followed by a key frame.
  absl::StatusOr<rigless::FrameEncoder> encoder = rigless::FrameEncoder::Create(box);
  if (encoder.ok()) {
    std::string seed;
    AppendU8(seed, rigless::fuzz::FrameOptionsByte(16, /*linear=*/true, /*step=*/false));
    for (int a = 0; a < 3; ++a) AppendF32(seed, box.min[a]);
    for (int a = 0; a < 3; ++a) AppendF32(seed, box.max[a]);
    Vertices far = frames[0];
    far.col(0).array() += 10 * (box.max[0] - box.min[0]);
    const Vertices* const poses[] = {&far, &frames[0]};
    for (const Vertices* f : poses) {
      absl::StatusOr<rigless::EncodedFrame> e = encoder->Encode(*f);
      if (!e.ok()) break;
      AppendU8(seed, static_cast<uint8_t>(static_cast<int>(e->encoding) | (e->deflated ? 8 : 0)));
      AppendU32(seed, static_cast<uint32_t>(e->vertex_count));
      WriteFramed(seed, e->bytes);
    }
    Write("frame", absl::StrCat(stem, "-raw-then-key"), seed);
  }
}

void ProtoSeeds(const std::string& stem, const Mesh& rest, const std::vector<Vertices>& frames) {
  if (rest.num_vertices() > kMaxFrameSeedVertices || frames.empty()) return;
  absl::StatusOr<std::string> draco = rigless::EncodeDraco(rest);
  if (!draco.ok()) return;
  const std::string id = rigless::Sha256Hex(*draco);
  const rigless::QuantizationBox box = rigless::BoxAround(rest.vertices);
  using Kind = rigless::fuzz::ProtoKind;

  {  // UploadMesh: header, then the bytes in chunks.
    std::string seed;
    AppendU8(seed, static_cast<uint8_t>(Kind::kUploadMesh));
    v1::UploadMeshRequest header;
    header.mutable_header()->set_mesh_id(id);
    header.mutable_header()->set_total_bytes(draco->size());
    header.mutable_header()->set_name(stem);
    WriteFramed(seed, header.SerializeAsString());
    constexpr size_t kChunk = 16 * 1024;
    for (size_t at = 0; at < draco->size(); at += kChunk) {
      v1::UploadMeshRequest chunk;
      chunk.set_chunk(draco->substr(at, kChunk));
      WriteFramed(seed, chunk.SerializeAsString());
    }
    Write("proto", absl::StrCat(stem, "-upload"), seed);
  }
  {  // StreamTransfer: header, then delta-coded frames.
    rigless::FrameCodecOptions coding;
    absl::StatusOr<rigless::FrameEncoder> encoder = rigless::FrameEncoder::Create(box, coding);
    if (!encoder.ok()) return;
    std::string seed;
    AppendU8(seed, static_cast<uint8_t>(Kind::kStreamTransfer));
    v1::StreamTransferRequest header;
    v1::StreamHeader* h = header.mutable_header();
    h->set_source_mesh_id(id);
    h->set_target_mesh_id(id);
    h->set_first_frame_index(7);
    h->set_frame_count(frames.size());
    h->mutable_options()->set_temporal_smoothing(0.5f);
    h->mutable_options()->set_refine_iterations(2);
    *h->mutable_options()->mutable_output_coding() = rigless::wire::DefaultCoding();
    rigless::wire::BoxToProto(box, h->mutable_source_box());
    rigless::wire::CodingToProto(coding, h->mutable_source_coding());
    WriteFramed(seed, header.SerializeAsString());
    for (size_t i = 0; i < frames.size(); ++i) {
      absl::StatusOr<rigless::EncodedFrame> e = encoder->Encode(frames[i]);
      if (!e.ok()) return;
      v1::StreamTransferRequest frame;
      frame.mutable_frame()->set_index(7 + i);
      rigless::wire::FrameToProto(*e, frame.mutable_frame()->mutable_positions());
      WriteFramed(seed, frame.SerializeAsString());
    }
    Write("proto", absl::StrCat(stem, "-stream"), seed);
  }
  {  // Transfer: one quantised key frame, and one raw frame.
    for (bool raw : {false, true}) {
      rigless::FrameCodecOptions coding{.bits = 14, .delta = false, .deflate = !raw};
      absl::StatusOr<rigless::FrameEncoder> encoder = rigless::FrameEncoder::Create(box, coding);
      if (!encoder.ok()) return;
      Vertices pose = frames.back();
      if (raw) pose.col(1).array() += 10 * (box.max[1] - box.min[1]);
      absl::StatusOr<rigless::EncodedFrame> e = encoder->Encode(pose);
      if (!e.ok()) return;
      v1::TransferRequest request;
      request.set_source_mesh_id(id);
      request.set_target_mesh_id(id);
      request.mutable_options()->set_analytic(raw);
      rigless::wire::FrameToProto(*e, request.mutable_source_positions());
      if (!raw) {
        rigless::wire::BoxToProto(box, request.mutable_source_box());
        rigless::wire::CodingToProto(coding, request.mutable_source_coding());
      }
      std::string seed;
      AppendU8(seed, static_cast<uint8_t>(Kind::kTransfer));
      WriteFramed(seed, request.SerializeAsString());
      Write("proto", absl::StrCat(stem, raw ? "-transfer-raw" : "-transfer"), seed);
    }
  }
}

// The header and the first `frames` frame lines of a BVH file, "Frames:" set to match.
std::string CutBvh(const std::string& text, int frames) {
  std::string out;
  int frame_lines = -1;  // counting starts after "Frame Time:"
  size_t at = 0;
  while (at < text.size() && frame_lines < frames) {
    size_t end = text.find('\n', at);
    if (end == std::string::npos) end = text.size();
    const std::string line = text.substr(at, end - at);
    at = end + 1;
    if (line.rfind("Frames:", 0) == 0) {
      out += "Frames: " + std::to_string(frames) + "\n";
      continue;
    }
    out += line + "\n";
    if (frame_lines >= 0) ++frame_lines;
    if (line.rfind("Frame Time:", 0) == 0) frame_lines = 0;
  }
  return out;
}

void SyntheticSeeds() {
  const Mesh sphere = Sphere(8, 12);
  // Six frames: enough for linear (second-order) chains after the key frame.
  const std::vector<Vertices> frames = Wave(sphere, 6);
  DracoSeeds("synthetic-sphere", sphere);
  FrameSeeds("synthetic-sphere", sphere, frames);
  ProtoSeeds("synthetic-sphere", sphere, frames);

  // OpenMesh formats, written by WriteMesh (OBJ/OFF ASCII, PLY/STL binary) and by hand.
  const fs::path scratch = out_root / ".scratch";
  fs::create_directories(scratch);
  for (const char* ext : rigless::fuzz::kMeshFormats) {
    const fs::path file = scratch / absl::StrCat("sphere.", ext);
    if (rigless::WriteMesh(file, Sphere(4, 6)).ok()) {
      Write("mesh", absl::StrCat("synthetic-sphere.", ext),
            Prefixed(IndexOf(rigless::fuzz::kMeshFormats, ext), ReadAll(file)));
    }
  }
  fs::remove_all(scratch);
  Write("mesh", "synthetic-quad.obj",
        Prefixed(0, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n"));
  Write("mesh", "synthetic-tetra-ascii.ply",
        Prefixed(1,
                 "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float "
                 "y\nproperty float z\nelement face 4\nproperty list uchar int "
                 "vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 "
                 "3\n3 0 3 2\n3 1 2 3\n"));
  Write("mesh", "synthetic-tetra-ascii.stl",
        Prefixed(3,
                 "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex "
                 "0 1 0\nendloop\nendfacet\nendsolid t\n"));

  Write("bvh", "synthetic.bvh",
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\n  JOINT Spine\n  {\n    OFFSET 0 5 0\n    CHANNELS 3 "
        "Zrotation Xrotation Yrotation\n    End Site\n    {\n      OFFSET 0 5 0\n    }\n  }\n}\n"
        "MOTION\nFrames: 2\nFrame Time: 0.0333333\n0 0 0 0 0 0 0 0 0\n1 2 3 10 20 30 5 5 5\n");
}

void AssetSeeds(const fs::path& shared) {
  const fs::path assets = shared / "assets";
  // Characters as they are (the GLB/glTF files of the asset families).
  std::vector<fs::path> characters;
  for (const auto& entry : fs::recursive_directory_iterator(assets)) {
    const std::string ext = entry.path().extension().string();
    if (entry.is_regular_file() && (ext == ".glb" || ext == ".gltf"))
      characters.push_back(entry.path());
  }
  std::sort(characters.begin(), characters.end());
  int loaded = 0;
  for (const fs::path& path : characters) {
    const std::string stem =
        absl::StrCat(path.parent_path().filename().string(), "-", path.stem().string());
    if (fs::file_size(path) <= kMaxCharacterSeed) {
      const uint8_t format =
          IndexOf(rigless::fuzz::kCharacterFormats, path.extension().string().substr(1));
      Write("character", stem + path.extension().string(), Prefixed(format, ReadAll(path)));
    }
    // Meshes and frames of a handful of small animated characters.
    if (loaded >= 5 || fs::file_size(path) > 260 * 1024) continue;
    absl::StatusOr<rigless::Character> c = rigless::LoadCharacter(path);
    if (!c.ok() || c->clips.empty() || c->rest.num_vertices() > kMaxFrameSeedVertices) continue;
    ++loaded;
    std::vector<Vertices> frames;
    const rigless::AnimationClip& clip = c->clips[0];
    for (int k = 0; k < 4; ++k) {
      frames.push_back(
          rigless::PoseAtTime(*c, 0, clip.start_s + (clip.duration_s - clip.start_s) * k / 4));
    }
    DracoSeeds(stem, c->rest);
    FrameSeeds(stem, c->rest, frames);
    ProtoSeeds(stem, c->rest, frames);
  }

  // BVH: the real files cut to a few frames, for the BVH parser and for assimp.
  for (const auto& entry : fs::directory_iterator(assets / "mocap-bvh")) {
    if (entry.path().extension() != ".bvh") continue;
    const std::string cut = CutBvh(ReadAll(entry.path()), 6);
    Write("bvh", entry.path().filename().string(), cut);
    Write("character", entry.path().filename().string(),
          Prefixed(IndexOf(rigless::fuzz::kCharacterFormats, "bvh"), cut));
  }

  // OpenMesh: small evaluation meshes as they are, and one rewritten in every format.
  std::vector<fs::path> meshes;
  for (const auto& entry : fs::directory_iterator(shared / "eval/dev/meshes")) {
    if (entry.path().extension() == ".obj" && fs::file_size(entry.path()) <= kMaxMeshSeed &&
        entry.path().stem().string().find("__v") == std::string::npos) {
      meshes.push_back(entry.path());
    }
  }
  std::sort(meshes.begin(), meshes.end());
  if (meshes.size() > 6) meshes.resize(6);
  for (const fs::path& path : meshes) {
    Write("mesh", path.filename().string(), Prefixed(0, ReadAll(path)));
  }
  if (!meshes.empty()) {
    absl::StatusOr<Mesh> mesh = rigless::ReadMesh(meshes.front());
    const fs::path scratch = out_root / ".scratch";
    fs::create_directories(scratch);
    for (const char* ext : {"ply", "off", "stl"}) {
      const fs::path file = scratch / absl::StrCat("mesh.", ext);
      if (mesh.ok() && rigless::WriteMesh(file, *mesh).ok()) {
        Write("mesh", absl::StrCat(meshes.front().stem().string(), ".", ext),
              Prefixed(IndexOf(rigless::fuzz::kMeshFormats, ext), ReadAll(file)));
      }
    }
    fs::remove_all(scratch);
  }
}

}  // namespace

int main(int argc, char** argv) {
  fs::path repo = ".";
  fs::path shared;
  bool synthetic_only = false;
  std::string out, repo_arg = ".", shared_arg;
  CLI::App app("Builds the seed corpora of the fuzz targets (docs/fuzzing.md).",
               "rigless_fuzz_seeds");
  app.add_option("--out", out, "the corpus folder (one subfolder per target)")->required();
  app.add_option("--repo", repo_arg, "the repository (models/)")->capture_default_str();
  app.add_option("--shared", shared_arg,
                 "the shared assets (default: $RIGLESS_SHARED, else ../shared)");
  app.add_flag("--synthetic-only", synthetic_only, "only the seeds made in code");
  if (std::optional<int> exit = rigless::cli::Parse(app, argc, argv)) return *exit;
  out_root = out;
  repo = repo_arg;
  shared = shared_arg;
  if (shared.empty()) {
    const char* env = std::getenv("RIGLESS_SHARED");
    shared = env != nullptr && *env != '\0' ? fs::path(env) : repo / ".." / "shared";
  }
  fs::create_directories(out_root);

  SyntheticSeeds();
  for (const char* model : {"tiny", "default"}) {
    const fs::path path = repo / "models" / model / "model.safetensors";
    if (fs::exists(path)) Write("weights", absl::StrCat(model, ".safetensors"), ReadAll(path));
  }
  if (!synthetic_only) {
    std::error_code ec;
    if (!fs::is_directory(shared / "assets", ec) ||
        !fs::is_directory(shared / "eval/dev/meshes", ec)) {
      const char* ci = std::getenv("CI");
      const bool in_ci = ci != nullptr && std::string_view(ci) == "true";
      std::fprintf(stderr, "rigless_fuzz_seeds: %s: no shared assets at %s (set RIGLESS_SHARED)\n",
                   in_ci ? "error" : "warning", shared.c_str());
      if (in_ci) return 1;
    } else {
      AssetSeeds(shared);
    }
  }
  for (const auto& [target, n] : counts) std::printf("%-10s %d seeds\n", target.c_str(), n);
  return 0;
}

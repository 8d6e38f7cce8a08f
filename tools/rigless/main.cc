// rigless: the command line of the service.
//
//   rigless retarget --source walk.glb [--clip NAME] --target mesh.obj --out result.glb
//   rigless skinning MESH --out parts.png|parts.ply
//   rigless serve [server flags]          (the server; same flags as rigless-server)
//   rigless health --server ADDR          (exit 0 iff SERVING: container health checks)
//   rigless info --server ADDR            (model and limits of a server)
//   rigless info FILE                     (meshes, materials, skeleton, clips of a file)
//   rigless --version
//
// retarget and skinning talk to --server ADDR, or without it to an in-process server on
// a loopback port with the shipped model, so the same code path is exercised either way.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"
#include "client/client.h"
#include "core/base/read_file.h"
#include "core/base/status_macros.h"
#include "core/base/version.h"
#include "core/io/asset_info.h"
#include "core/io/bvh.h"
#include "core/io/bvh_body.h"
#include "core/io/character.h"
#include "core/io/gltf_writer.h"
#include "core/io/mesh_io.h"
#include "core/io/skinned_export.h"
#include "core/render/contact_sheet.h"
#include "core/render/palette.h"
#include "core/skinning/lbs_fit.h"
#include "nlohmann/json.hpp"
#include "server/log.h"
#include "server/run.h"
#include "server/server.h"

namespace rigless::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr char kUsage[] =
    "usage: rigless COMMAND [flags]\n"
    "\n"
    "commands:\n"
    "  retarget   transfer the motion of an animated source onto a target character\n"
    "  skinning   the predicted parts of a mesh, coloured (PNG picture or PLY)\n"
    "  serve      run the server (flags: rigless serve --help)\n"
    "  health     check a server's gRPC health; exit 0 iff SERVING\n"
    "  info       what a file holds (meshes, materials, skeleton, clips): rigless info FILE;\n"
    "             or a server's model and limits: rigless info --server ADDR\n"
    "  load       a load generator: concurrent streams over many targets, frames/s and\n"
    "             latency percentiles\n"
    "\n"
    "`rigless COMMAND --help` explains each; `rigless --version` prints the version.\n"
    "\n"
    "exit codes:\n"
    "  0  success\n"
    "  1  the work failed: a server error or an unreachable server, a file that cannot be\n"
    "     written, a server that is not SERVING (health)\n"
    "  2  usage or input error, before or without doing the work: an unknown command or\n"
    "     flag, a bad value, an unknown output extension, a missing or unreadable input\n"
    "     file, an input that is not valid (bad mesh, no clip of that name)\n";

constexpr char kRetargetUsage[] =
    "usage: rigless retarget --source FILE_OR_DIR [--clip NAME] --target FILE --out OUT\n"
    "                        [--sheet PNG] [--fps F | --frames N] [--server ADDR] [options]\n"
    "\n"
    "  --source FILE     a skinned, animated character assimp reads (glTF/GLB, FBX, X, DAE, ...)\n"
    "  --source F.bvh    or motion capture (BVH): a body of prisms along its bones drives\n"
    "                    the target (shown in --sheet)\n"
    "  --source DIR      or a folder of posed OBJ/PLY frames (sorted by name), all with the\n"
    "                    vertex order of --source-rest (default: the first frame)\n"
    "  --source-rest F   rest mesh of a frame folder\n"
    "  --clip NAME       clip of an animated source (default: its first clip)\n"
    "  --fps F           frames per second sampled from the clip or BVH (default 30)\n"
    "  --frames N        or exactly N frames evenly over the clip or BVH\n"
    "  --target FILE     the character to pose: a mesh (OBJ, PLY, OFF, STL) or any file\n"
    "                    assimp reads\n"
    "  --out FILE        .glb/.gltf (glTF), .fbx, .dae (COLLADA): the target file itself,\n"
    "                    every mesh, material, texture and UV kept, with a skin of one\n"
    "                    joint per part and one animation (its own skin and clips replaced)\n"
    "  --out DIR/        or one OBJ per frame (frame_0000.obj, ...) in target vertex order\n"
    "                    (a name without extension, or an existing folder)\n"
    "  --output-mode M   skinned (default) or morph: a .glb with one morph target per frame\n"
    "                    (the rest mesh only: no materials; about 24 bytes per vertex/frame)\n"
    "  --influences N    joints per vertex in skinned output: 8 (default: JOINTS_0/1 and\n"
    "                    WEIGHTS_0/1) or 4 (JOINTS_0/WEIGHTS_0 only; a little less exact)\n"
    "  --sheet PNG       also a contact sheet: source frames above, results below\n"
    "  --server ADDR     a rigless server (host:port); default: an in-process server with\n"
    "                    --model (default: the shipped model, share/rigless/models/default\n"
    "                    beside the installed binary, or models/default in the source tree)\n"
    "  --analytic        the analytic baseline (no decoder)\n"
    "  --refine N        edge-length refinement iterations on the target (0..50)\n"
    "  --smoothing S     temporal smoothing of the part transforms, 0..0.95 (default 0)\n"
    "  --token-file F    bearer token for the server; --tls-ca F / --tls-cert F --tls-key F\n"
    "                    for TLS / mTLS (PEM files)\n";

constexpr char kSkinningUsage[] =
    "usage: rigless skinning MESH --out parts.png|parts.ply [--server ADDR] [--model W]\n"
    "\n"
    "Colours every vertex of MESH (OBJ, PLY, OFF, STL or any file assimp reads) by its most\n"
    "weighted predicted part (same colour = same part across characters). .png: front and\n"
    "side renders; .ply: the mesh with per-vertex colours for a DCC tool.\n";

struct Args {
  std::vector<std::string> positional;
  std::map<std::string, std::string> values;
  std::vector<std::string> switches;
  bool Has(const std::string& name) const {
    return values.count(name) > 0 ||
           std::find(switches.begin(), switches.end(), name) != switches.end();
  }
  std::string Get(const std::string& name, const std::string& fallback = "") const {
    auto it = values.find(name);
    return it == values.end() ? fallback : it->second;
  }
};

// Flags with values and boolean switches; anything else is an error naming it.
absl::StatusOr<Args> ParseArgs(const std::vector<std::string>& argv,
                               const std::vector<std::string>& with_value,
                               const std::vector<std::string>& switches) {
  Args args;
  for (size_t i = 0; i < argv.size(); ++i) {
    const std::string& a = argv[i];
    if (a.rfind("--", 0) != 0) {
      args.positional.push_back(a);
      continue;
    }
    std::string name = a.substr(2), value;
    bool inline_value = false;
    if (size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      inline_value = true;
    }
    if (std::find(switches.begin(), switches.end(), name) != switches.end()) {
      args.switches.push_back(name);
      continue;
    }
    if (std::find(with_value.begin(), with_value.end(), name) == with_value.end()) {
      return absl::InvalidArgumentError(absl::StrCat("unknown flag --", name));
    }
    if (!inline_value) {
      if (i + 1 >= argv.size()) return absl::InvalidArgumentError("--" + name + " needs a value");
      value = argv[++i];
    }
    args.values[name] = value;
  }
  return args;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool IsPlainMesh(const fs::path& path) {
  const std::string ext = Lower(path.extension().string());
  return ext == ".obj" || ext == ".ply" || ext == ".off" || ext == ".stl";
}

absl::StatusOr<Mesh> LoadRest(const fs::path& path) {
  if (IsPlainMesh(path)) return ReadMesh(path);
  RIGLESS_ASSIGN_OR_RETURN(Character character, LoadCharacter(path));
  return std::move(character.rest);
}

// A file named on the command line: unreadable is a usage error (exit code 2).
absl::StatusOr<std::string> ReadText(const std::string& path, const std::string& what) {
  absl::StatusOr<std::string> bytes = ReadFileBytes(path, what);
  if (!bytes.ok()) return absl::InvalidArgumentError(bytes.status().message());
  return bytes;
}

// The shipped model: $RIGLESS_MODEL, else share/rigless beside the installed binary, else
// the source tree the binary was built in, else models/default under the working folder.
std::string DefaultModel() {
  if (const char* env = std::getenv("RIGLESS_MODEL"); env != nullptr && *env != '\0') return env;
  const fs::path relative = "models/default/model.safetensors";
  std::error_code error;
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  if (!error) {
    const fs::path bin = exe.parent_path();
    for (const fs::path& candidate :
         {bin / "../share/rigless" / relative, bin / "../../../.." / relative}) {
      if (fs::is_regular_file(candidate, error)) return candidate.lexically_normal().string();
    }
  }
  return relative.string();
}

// The server to talk to: --server, or an in-process one that lives as long as this.
struct Connection {
  std::unique_ptr<server::RiglessServer> local;
  std::unique_ptr<Client> client;
};

absl::StatusOr<Connection> Connect(const Args& args) {
  Connection c;
  ClientOptions options;
  if (args.Has("server")) {
    options.address = args.Get("server");
  } else {
    server::ServerOptions local;
    local.listen = "127.0.0.1:0";
    local.metrics_listen = "";
    local.model = args.Get("model", DefaultModel());
    local.service.replica = "in-process";
    server::SetLogLevel(server::LogLevel::kWarning);
    absl::StatusOr<std::unique_ptr<server::RiglessServer>> started =
        server::RiglessServer::Start(local);
    if (!started.ok()) {
      return absl::Status(started.status().code(),
                          absl::StrCat("in-process server: ", started.status().message(),
                                       " (give --model, or --server ADDR)"));
    }
    c.local = *std::move(started);
    options.address = c.local->address();
  }
  if (args.Has("token-file")) {
    RIGLESS_ASSIGN_OR_RETURN(std::string token, ReadText(args.Get("token-file"), "token file"));
    options.auth_token = std::string(absl::StripAsciiWhitespace(token));
  }
  if (args.Has("tls-ca") || args.Has("tls-cert")) {
    options.tls = true;
    if (args.Has("tls-ca")) {
      RIGLESS_ASSIGN_OR_RETURN(options.tls_root_ca, ReadText(args.Get("tls-ca"), "TLS CA"));
    }
    if (args.Has("tls-cert")) {
      RIGLESS_ASSIGN_OR_RETURN(options.tls_client_cert,
                               ReadText(args.Get("tls-cert"), "TLS certificate"));
      RIGLESS_ASSIGN_OR_RETURN(options.tls_client_key, ReadText(args.Get("tls-key"), "TLS key"));
    }
  }
  if (args.Has("window")) {
    if (!absl::SimpleAtoi(args.Get("window"), &options.window) || options.window < 1 ||
        options.window > 64) {
      return absl::InvalidArgumentError("--window must be 1..64");
    }
  }
  if (args.Has("attempts")) {
    if (!absl::SimpleAtoi(args.Get("attempts"), &options.max_attempts) ||
        options.max_attempts < 1 || options.max_attempts > 100) {
      return absl::InvalidArgumentError("--attempts must be 1..100");
    }
  }
  options.own_connection = args.Has("own-connection");
  RIGLESS_ASSIGN_OR_RETURN(c.client, Client::Create(options));
  return c;
}

// The source motion: rest mesh plus frames, from a character clip or a frame folder.
struct SourceMotion {
  Mesh rest;
  std::vector<Vertices> frames;
  std::string description;
  double fps = 30;  // rate of `frames`
};

// How many frames to sample over `duration_s` seconds: --frames N, or --fps (default 30).
absl::StatusOr<int> FrameCount(const Args& args, double duration_s, double* fps) {
  int count = 0;
  *fps = 30;
  if (args.Has("fps") && (!absl::SimpleAtod(args.Get("fps"), fps) || !(*fps > 0) || *fps > 1000)) {
    return absl::InvalidArgumentError("--fps must be in (0, 1000], got '" + args.Get("fps") + "'");
  }
  if (args.Has("frames")) {
    if (!absl::SimpleAtoi(args.Get("frames"), &count) || count < 1 || count > 100000) {
      return absl::InvalidArgumentError("--frames must be 1..100000, got '" + args.Get("frames") +
                                        "'");
    }
    if (!args.Has("fps") && count > 1 && duration_s > 0) *fps = (count - 1) / duration_s;
  } else {
    count = std::max(1, static_cast<int>(duration_s * *fps) + 1);
  }
  return count;
}

// A BVH file as a source: the body of its skeleton (core/io/bvh_body.h) in its motion.
absl::StatusOr<SourceMotion> LoadBvhSource(const Args& args, const fs::path& path) {
  absl::StatusOr<BvhMotion> bvh = ReadBvh(path);
  if (!bvh.ok()) return absl::InvalidArgumentError(bvh.status().message());
  RIGLESS_ASSIGN_OR_RETURN(BvhBody body, BuildBvhBody(*bvh));
  const double duration = (bvh->num_frames() - 1) * bvh->frame_time;
  SourceMotion motion;
  RIGLESS_ASSIGN_OR_RETURN(const int count, FrameCount(args, duration, &motion.fps));
  for (int f = 0; f < count; ++f) {
    const double t = count == 1 ? 0.0 : duration * f / (count - 1);
    const int frame =
        std::clamp(static_cast<int>(std::lround(t / bvh->frame_time)), 0, bvh->num_frames() - 1);
    RIGLESS_ASSIGN_OR_RETURN(Vertices posed, PoseBvhBody(*bvh, body, frame));
    motion.frames.push_back(std::move(posed));
  }
  motion.rest = std::move(body.rest);
  motion.description = absl::StrCat(path.filename().string(), " (", bvh->joints.size(),
                                    " joints, body of ", body.bones.size(), " bones)");
  return motion;
}

absl::StatusOr<SourceMotion> LoadSource(const Args& args) {
  const fs::path path = args.Get("source");
  SourceMotion motion;
  if (fs::is_directory(path)) {
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(path)) {
      if (entry.is_regular_file() && IsPlainMesh(entry.path())) files.push_back(entry.path());
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(path.string(), " holds no OBJ/PLY frames"));
    }
    if (args.Has("source-rest")) {
      RIGLESS_ASSIGN_OR_RETURN(motion.rest, ReadMesh(args.Get("source-rest")));
    } else {
      RIGLESS_ASSIGN_OR_RETURN(motion.rest, ReadMesh(files.front()));
    }
    for (size_t i = 0; i < files.size(); ++i) {
      RIGLESS_ASSIGN_OR_RETURN(Mesh frame, ReadMesh(files[i]));
      if (frame.num_vertices() != motion.rest.num_vertices()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "source frame ", i, " (", files[i].filename().string(), ") has ", frame.num_vertices(),
            " vertices; the source rest has ", motion.rest.num_vertices()));
      }
      motion.frames.push_back(std::move(frame.vertices));
    }
    motion.description = absl::StrCat(path.filename().string(), " (", files.size(), " frames)");
    return motion;
  }
  if (Lower(path.extension().string()) == ".bvh") return LoadBvhSource(args, path);
  RIGLESS_ASSIGN_OR_RETURN(Character character, LoadCharacter(path));
  if (character.clips.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(path.string(), " has no animation clips"));
  }
  int clip = 0;
  if (args.Has("clip")) {
    clip = FindClip(character, args.Get("clip"));
    if (clip < 0) {
      std::string names;
      for (const auto& c : character.clips)
        absl::StrAppend(&names, names.empty() ? "" : ", ", c.name);
      return absl::NotFoundError(
          absl::StrCat(path.string(), " has no clip '", args.Get("clip"), "'; its clips: ", names));
    }
  }
  const AnimationClip& c = character.clips[clip];
  RIGLESS_ASSIGN_OR_RETURN(const int count, FrameCount(args, c.duration_s, &motion.fps));
  for (int f = 0; f < count; ++f) {
    const double t = c.start_s + (count == 1 ? 0.0 : c.duration_s * f / (count - 1));
    motion.frames.push_back(PoseAtTime(character, clip, t));
  }
  motion.rest = std::move(character.rest);
  motion.description = absl::StrCat(path.filename().string(), " '", c.name, "'");
  return motion;
}

// A progress bar on a terminal (redrawn at most every 100 ms); on a pipe or log file, a
// line every 10 % so logs stay readable.
class Progress {
 public:
  explicit Progress(size_t total) : total_(total), tty_(isatty(fileno(stderr)) != 0) {}
  void Update(size_t done) {
    const double seconds = std::chrono::duration<double>(Clock::now() - start_).count();
    const double rate = seconds > 0 ? done / seconds : 0.0;
    if (tty_) {
      if (done != total_ && seconds - last_draw_ < 0.1) return;
      last_draw_ = seconds;
      constexpr size_t kWidth = 30;
      const size_t filled = total_ == 0 ? kWidth : kWidth * done / total_;
      std::fprintf(stderr, "\r[%s%s] %zu/%zu frames  %.1f frames/s",
                   std::string(filled, '#').c_str(), std::string(kWidth - filled, ' ').c_str(),
                   done, total_, rate);
      if (done == total_) std::fprintf(stderr, "\n");
    } else if (done == total_ || done * 10 / total_ != (done - 1) * 10 / total_) {
      std::fprintf(stderr, "%zu/%zu frames, %.1f frames/s\n", done, total_, rate);
    }
  }

 private:
  const size_t total_;
  const bool tty_;
  const Clock::time_point start_ = Clock::now();
  double last_draw_ = -1;
};

absl::Status WriteSheet(const std::string& path, const SourceMotion& source, const Mesh& target,
                        const std::vector<Vertices>& results, const std::string& title) {
  const int frames = static_cast<int>(results.size());
  const int shown = std::min(frames, 8);
  std::vector<Mesh> source_meshes, result_meshes;
  for (int k = 0; k < shown; ++k) {
    const int f = shown == 1 ? 0 : k * (frames - 1) / (shown - 1);
    source_meshes.push_back(Mesh{source.frames[f], source.rest.faces});
    result_meshes.push_back(Mesh{results[f], target.faces});
  }
  std::vector<std::vector<render::SheetTile>> rows(2);
  for (int k = 0; k < shown; ++k) {
    const int f = shown == 1 ? 0 : k * (frames - 1) / (shown - 1);
    rows[0].push_back({&source_meshes[k], {}, render::View::kFront, absl::StrCat("source ", f), 0});
    rows[1].push_back({&result_meshes[k], {}, render::View::kFront, absl::StrCat("result ", f), 1});
  }
  render::ContactSheetOptions options;
  options.tile_width = options.tile_height = 256;
  options.title = title;
  RIGLESS_ASSIGN_OR_RETURN(render::Image sheet, render::RenderContactSheet(rows, options));
  return render::WritePng(sheet, path);
}

absl::Status TransferOptionsFromArgs(const Args& args, v1::TransferOptions* options) {
  options->set_analytic(args.Has("analytic"));
  if (args.Has("refine")) {
    int n = 0;
    if (!absl::SimpleAtoi(args.Get("refine"), &n) || n < 0 || n > 50) {
      return absl::InvalidArgumentError("--refine must be 0..50");
    }
    options->set_refine_iterations(static_cast<uint32_t>(n));
  }
  if (args.Has("smoothing")) {
    float s = 0;
    if (!absl::SimpleAtof(args.Get("smoothing"), &s) || s < 0 || s > 0.95f) {
      return absl::InvalidArgumentError("--smoothing must be in [0, 0.95]");
    }
    options->set_temporal_smoothing(s);
  }
  return absl::OkStatus();
}

// What --out asks for, decided before any work.
struct OutputPlan {
  enum class Kind { kSkinned, kMorph, kObjFolder } kind = Kind::kSkinned;
  std::string path;
  int influences = 8;
};

absl::StatusOr<OutputPlan> PlanOutput(const Args& args) {
  OutputPlan plan;
  plan.path = args.Get("out");
  const std::string mode = args.Get("output-mode", "skinned");
  if (mode != "skinned" && mode != "morph") {
    return absl::InvalidArgumentError("--output-mode must be skinned or morph, got '" + mode + "'");
  }
  if (args.Has("influences")) {
    if (!absl::SimpleAtoi(args.Get("influences"), &plan.influences) ||
        (plan.influences != 4 && plan.influences != 8)) {
      return absl::InvalidArgumentError("--influences must be 4 or 8, got '" +
                                        args.Get("influences") + "'");
    }
  }
  const fs::path out(plan.path);
  const std::string ext = Lower(out.extension().string());
  std::error_code error;
  if (ext.empty() || fs::is_directory(out, error) || plan.path.back() == '/') {
    plan.kind = OutputPlan::Kind::kObjFolder;
    return plan;
  }
  if (mode == "morph") {
    if (ext != ".glb") {
      return absl::InvalidArgumentError(
          absl::StrCat("--out ", plan.path,
                       ": morph-target output is written as .glb only (or a folder of "
                       "OBJ frames); '",
                       ext, "' needs --output-mode skinned"));
    }
    plan.kind = OutputPlan::Kind::kMorph;
    return plan;
  }
  if (!IsSkinnedOutputExtension(ext)) {
    return absl::InvalidArgumentError(absl::StrCat("--out ", plan.path, ": unknown extension '",
                                                   ext, "'; write ", kSkinnedOutputExtensions,
                                                   " or a folder of OBJ frames (DIR/)"));
  }
  const fs::path folder = out.parent_path().empty() ? fs::path(".") : out.parent_path();
  if (!fs::is_directory(folder, error)) {
    return absl::InvalidArgumentError("--out " + plan.path + ": folder " + folder.string() +
                                      " does not exist");
  }
  return plan;
}

// The target: its rest mesh and, for a character file, what the loader kept and dropped.
struct TargetAsset {
  fs::path path;
  Mesh rest;
  std::optional<Character> character;  // absent for a plain mesh
  std::vector<MeshSource> sources;
};

absl::StatusOr<TargetAsset> LoadTarget(const fs::path& path) {
  TargetAsset target;
  target.path = path;
  if (IsPlainMesh(path)) {
    RIGLESS_ASSIGN_OR_RETURN(target.rest, ReadMesh(path));
    target.sources = SourcesForPlainMesh(target.rest, path.stem().string());
    return target;
  }
  RIGLESS_ASSIGN_OR_RETURN(Character character, LoadCharacter(path));
  target.rest = character.rest;
  target.sources = character.sources;
  target.character = std::move(character);
  return target;
}

// The part names of the server's model (ModelConfig::part_names), or empty.
std::vector<std::string> PartNames(Client& client) {
  absl::StatusOr<v1::ModelInfo> info = client.ModelInfo();
  if (!info.ok()) return {};
  const nlohmann::json config =
      nlohmann::json::parse(info->model_config_json(), nullptr, /*allow_exceptions=*/false);
  std::vector<std::string> names;
  if (config.is_object() && config.contains("part_names") && config["part_names"].is_array()) {
    for (const auto& name : config["part_names"]) {
      names.push_back(name.is_string() ? name.get<std::string>() : std::string());
    }
  }
  return names;
}

// The skin of the target that reproduces `results`: the server's top-k weights (GetSkinning)
// and, until part transforms travel on the wire, the transforms recovered from the vertex
// stream (core/skinning/lbs_fit.h). Prints how closely 8 and 4 influences reproduce it.
absl::Status WriteSkinned(const Args& args, const OutputPlan& plan, const TargetAsset& target,
                          const MeshRef& target_ref, const std::vector<Vertices>& results,
                          double fps, Client& client) {
  RIGLESS_ASSIGN_OR_RETURN(v1::GetSkinningResponse skinning, client.Skinning(target_ref));
  const int n = target.rest.num_vertices();
  const int top_k = static_cast<int>(skinning.top_k());
  if (static_cast<int>(skinning.vertex_count()) != n || top_k < 1 ||
      skinning.part_ids_size() != n * top_k || skinning.weights_size() != n * top_k) {
    return absl::InternalError(absl::StrCat("the server's skinning of ", target.path.string(),
                                            " has ", skinning.vertex_count(), " vertices x ", top_k,
                                            " influences; the target has ", n));
  }
  SparseWeights weights;
  weights.num_parts = static_cast<int>(skinning.num_parts());
  weights.parts.resize(n, top_k);
  weights.weights.resize(n, top_k);
  for (int i = 0; i < n * top_k; ++i) {
    weights.parts.data()[i] = static_cast<int32_t>(skinning.part_ids(i));
    weights.weights.data()[i] = skinning.weights(i);
  }
  std::vector<std::string> taken;
  if (target.character) taken = target.character->skeleton.joint_names;
  for (const MeshSource& s : target.sources) taken.push_back(s.node_name);
  const std::vector<std::string> names = PartNames(client);
  const Character* character = target.character ? &*target.character : nullptr;
  const float height =
      target.rest.vertices.col(1).maxCoeff() - target.rest.vertices.col(1).minCoeff();
  // The difference to the vertex stream with 8 and with 4 influences.
  double error[2] = {0, 0};
  int error_frame[2] = {0, 0}, error_vertex[2] = {0, 0};
  PartSkin written;
  for (int pass = 0; pass < 2; ++pass) {
    // Each skin's transforms are fitted with its own (renormalised) weights: the best skin
    // of that many influences, not the 8-influence transforms with weights cut off.
    const int influences = std::min(pass == 0 ? 8 : 4, top_k);
    RIGLESS_ASSIGN_OR_RETURN(const SparseWeights kept, KeepTopInfluences(weights, influences));
    RIGLESS_ASSIGN_OR_RETURN(const PartCentres centres,
                             PartWeightedCentres(target.rest.vertices, kept));
    RIGLESS_ASSIGN_OR_RETURN(std::unique_ptr<LbsFitter> fitter,
                             LbsFitter::Create(target.rest.vertices, kept, centres));
    std::vector<PartTransforms> transforms;
    for (size_t f = 0; f < results.size(); ++f) {
      RIGLESS_ASSIGN_OR_RETURN(
          PartTransforms t,
          fitter->Fit(results[f], transforms.empty() ? nullptr : &transforms.back()));
      transforms.push_back(std::move(t));
    }
    RIGLESS_ASSIGN_OR_RETURN(PartSkin skin,
                             BuildPartSkin(target.rest, character, kept, centres, transforms, names,
                                           taken, fps, influences));
    for (size_t f = 0; f < results.size(); ++f) {
      const Vertices played = PlayPartSkin(target.rest, skin, static_cast<int>(f));
      Eigen::Index vertex = 0;
      const double e = (played - results[f]).rowwise().norm().maxCoeff(&vertex) / height;
      if (e > error[pass]) {
        error[pass] = e;
        error_frame[pass] = static_cast<int>(f);
        error_vertex[pass] = static_cast<int>(vertex);
      }
    }
    if (influences == plan.influences || (pass == 0 && plan.influences > top_k)) {
      written = std::move(skin);
    }
  }
  std::fprintf(stderr,
               "skinned playback vs the vertex stream: max %.2g of the height with 8 influences "
               "(frame %d, vertex %d), %.2g with 4 (frame %d, vertex %d)\n",
               error[0], error_frame[0], error_vertex[0], error[1], error_frame[1],
               error_vertex[1]);
  // Anything that is not LBS of rigid part transforms (a per-vertex correction) cannot be
  // carried by a skin: refuse rather than write something else than what was computed.
  constexpr double kMaxSkinError = 1e-3;
  if (error[0] > kMaxSkinError) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the result is not linear blend skinning of rigid part transforms (frame ", error_frame[0],
        ", vertex ", error_vertex[0], " is ", error[0], " of the height away from any skin, limit ",
        kMaxSkinError,
        "): skinned output cannot carry it; use --output-mode morph or an OBJ folder"));
  }
  written.note =
      absl::StrCat("rigless ", kVersion, ": motion of ", args.Get("source"),
                   " retargeted; part transforms recovered from the vertex stream, ",
                   "max difference ", error[written.influences == 8 ? 0 : 1], " of the height");
  SkinnedWriteReport report;
  RIGLESS_RETURN_IF_ERROR(WriteSkinnedAsset(target.path, target.sources,
                                            target.character ? nullptr : &target.rest, character,
                                            written, plan.path, &report));
  for (const std::string& note : report.notes) std::fprintf(stderr, "note: %s\n", note.c_str());
  std::error_code size_error;
  const auto bytes = fs::file_size(plan.path, size_error);
  std::printf(
      "wrote %s (%s): %d skinned primitives, %d pieces re-parented to part joints, %d static; "
      "%d joints x %zu frames (%d bytes of animation per frame), %.1f KB\n",
      plan.path.c_str(), report.writer.c_str(), report.skinned_primitives, report.reparented_nodes,
      report.static_primitives, written.num_joints(), results.size(), 28 * written.num_joints() + 4,
      size_error ? 0.0 : bytes / 1e3);
  return absl::OkStatus();
}

absl::Status Retarget(const std::vector<std::string>& argv) {
  RIGLESS_ASSIGN_OR_RETURN(
      Args args, ParseArgs(argv,
                           {"source", "source-rest", "clip", "fps", "frames", "target", "out",
                            "sheet", "server", "model", "refine", "smoothing", "output-mode",
                            "influences", "token-file", "tls-ca", "tls-cert", "tls-key"},
                           {"analytic", "help"}));
  if (args.Has("help")) {
    std::cout << kRetargetUsage;
    return absl::OkStatus();
  }
  for (const char* required : {"source", "target", "out"}) {
    if (!args.Has(required)) {
      return absl::InvalidArgumentError(
          absl::StrCat("--", required, " is required\n\n", kRetargetUsage));
    }
  }
  RIGLESS_ASSIGN_OR_RETURN(const OutputPlan plan, PlanOutput(args));
  v1::TransferOptions options;
  RIGLESS_RETURN_IF_ERROR(TransferOptionsFromArgs(args, &options));
  RIGLESS_ASSIGN_OR_RETURN(SourceMotion source, LoadSource(args));
  RIGLESS_ASSIGN_OR_RETURN(TargetAsset target_asset, LoadTarget(args.Get("target")));
  const Mesh& target = target_asset.rest;
  if (target_asset.character) {
    for (const std::string& dropped : target_asset.character->report.dropped_meshes) {
      std::fprintf(stderr, "note: %s: not given to the network: %s%s\n", args.Get("target").c_str(),
                   dropped.c_str(),
                   plan.kind == OutputPlan::Kind::kSkinned
                       ? "; in the output it follows the part of its bone"
                       : "; left out of this output (skinned output keeps it)");
    }
  }
  RIGLESS_ASSIGN_OR_RETURN(Connection connection, Connect(args));

  RIGLESS_ASSIGN_OR_RETURN(MeshRef source_ref,
                           Client::PrepareMesh(source.rest, args.Get("source")));
  RIGLESS_ASSIGN_OR_RETURN(MeshRef target_ref, Client::PrepareMesh(target, args.Get("target")));
  const Clock::time_point upload_start = Clock::now();
  RIGLESS_ASSIGN_OR_RETURN(
      int uploaded, connection.client->EnsureMeshes({&source_ref, &target_ref}, target_ref.id));
  std::fprintf(stderr,
               "%s: %d of 2 meshes uploaded (%zu + %zu Draco bytes) and prepared in %.2f s\n",
               connection.local ? "in-process server" : args.Get("server").c_str(), uploaded,
               source_ref.draco.size(), target_ref.draco.size(),
               std::chrono::duration<double>(Clock::now() - upload_start).count());

  std::vector<Vertices> results(source.frames.size());
  Progress progress(results.size());
  const Clock::time_point start = Clock::now();
  StreamStats stats;
  RIGLESS_RETURN_IF_ERROR(connection.client->Stream(
      source_ref, target_ref,
      {source.frames.size(),
       [&](uint64_t i) -> absl::StatusOr<Vertices> { return source.frames[i]; }},
      options,
      [&](uint64_t i, Vertices v) {
        results[i] = std::move(v);
        progress.Update(i + 1);
        return absl::OkStatus();
      },
      &stats));
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  const double vertices = static_cast<double>(results.size()) * target.num_vertices();
  // The upload line above was written before the stream; a resume on a replica without the
  // meshes uploads them again, and the summary says so.
  std::string resumed;
  if (stats.resumes > 0) {
    resumed = absl::StrCat(" (", stats.resumes, stats.resumes == 1 ? " resume" : " resumes");
    if (stats.reuploads > 0) {
      absl::StrAppend(&resumed, "; ", stats.reuploads, stats.reuploads == 1 ? " mesh" : " meshes",
                      " uploaded again");
    }
    absl::StrAppend(&resumed, ")");
  }
  std::printf(
      "retargeted %zu frames of %s onto %s in %.2f s (%.1f ms/frame, %.1f frames/s); wire: "
      "%.2f bytes/vertex/frame down, %.2f up%s\n",
      results.size(), source.description.c_str(), fs::path(args.Get("target")).filename().c_str(),
      seconds, 1e3 * seconds / results.size(), results.size() / seconds,
      stats.bytes_received / vertices,
      stats.bytes_sent / (static_cast<double>(results.size()) * source.rest.num_vertices()),
      resumed.c_str());

  const std::string out = plan.path;
  if (plan.kind == OutputPlan::Kind::kSkinned) {
    RIGLESS_RETURN_IF_ERROR(WriteSkinned(args, plan, target_asset, target_ref, results, source.fps,
                                         *connection.client));
  } else if (plan.kind == OutputPlan::Kind::kMorph) {
    AnimatedMeshOptions glb;
    glb.name = fs::path(args.Get("target")).stem().string();
    glb.frames_per_second = source.fps;
    RIGLESS_RETURN_IF_ERROR(WriteAnimatedGlb(out, target, results, glb));
    std::error_code size_error;
    const auto bytes = fs::file_size(out, size_error);
    std::printf("wrote %s (%zu frames as morph targets), %.1f KB\n", out.c_str(), results.size(),
                size_error ? 0.0 : bytes / 1e3);
  } else {
    std::error_code error;
    fs::create_directories(out, error);
    if (error) return absl::InvalidArgumentError("cannot create folder " + out);
    for (size_t i = 0; i < results.size(); ++i) {
      RIGLESS_RETURN_IF_ERROR(WriteMesh(fs::path(out) / absl::StrFormat("frame_%04d.obj", i),
                                        Mesh{results[i], target.faces}));
    }
    std::printf("wrote %zu OBJ frames to %s\n", results.size(), out.c_str());
  }
  if (args.Has("sheet")) {
    RIGLESS_RETURN_IF_ERROR(
        WriteSheet(args.Get("sheet"), source, target, results,
                   absl::StrCat(source.description, " -> ",
                                fs::path(args.Get("target")).filename().string())));
    std::printf("wrote %s\n", args.Get("sheet").c_str());
  }
  return absl::OkStatus();
}

absl::Status WriteColoredPly(const std::string& path, const Mesh& mesh,
                             const std::vector<render::Rgb8>& colors) {
  std::ofstream out(path);
  if (!out) return absl::InvalidArgumentError("cannot write " + path);
  out << "ply\nformat ascii 1.0\ncomment rigless predicted parts\nelement vertex "
      << mesh.num_vertices()
      << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n"
         "property uchar green\nproperty uchar blue\nelement face "
      << mesh.num_faces() << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    out << mesh.vertices(i, 0) << ' ' << mesh.vertices(i, 1) << ' ' << mesh.vertices(i, 2) << ' '
        << int(colors[i].r) << ' ' << int(colors[i].g) << ' ' << int(colors[i].b) << '\n';
  }
  for (int f = 0; f < mesh.num_faces(); ++f) {
    out << "3 " << mesh.faces(f, 0) << ' ' << mesh.faces(f, 1) << ' ' << mesh.faces(f, 2) << '\n';
  }
  return out ? absl::OkStatus() : absl::InternalError("writing " + path + " failed");
}

absl::Status Skinning(const std::vector<std::string>& argv) {
  RIGLESS_ASSIGN_OR_RETURN(
      Args args,
      ParseArgs(argv, {"out", "server", "model", "token-file", "tls-ca", "tls-cert", "tls-key"},
                {"help"}));
  if (args.Has("help")) {
    std::cout << kSkinningUsage;
    return absl::OkStatus();
  }
  if (args.positional.size() != 1 || !args.Has("out")) {
    return absl::InvalidArgumentError(std::string("one MESH and --out are required\n\n") +
                                      kSkinningUsage);
  }
  RIGLESS_ASSIGN_OR_RETURN(Mesh mesh, LoadRest(args.positional[0]));
  RIGLESS_ASSIGN_OR_RETURN(Connection connection, Connect(args));
  RIGLESS_ASSIGN_OR_RETURN(MeshRef ref, Client::PrepareMesh(mesh, args.positional[0]));
  RIGLESS_ASSIGN_OR_RETURN(v1::GetSkinningResponse skinning, connection.client->Skinning(ref));
  std::vector<int> parts(skinning.dominant_part().begin(), skinning.dominant_part().end());
  const std::vector<render::Rgb8> colors = render::PartColors(parts);
  const std::string out = args.Get("out");
  const std::string ext = Lower(fs::path(out).extension().string());
  if (ext == ".ply") {
    RIGLESS_RETURN_IF_ERROR(WriteColoredPly(out, mesh, colors));
  } else if (ext == ".png") {
    std::vector<std::vector<render::SheetTile>> rows = {
        {{&mesh, colors, render::View::kFront, "front", 0},
         {&mesh, colors, render::View::kSide, "side", 0},
         {&mesh, colors, render::View::kBack, "back", 0}}};
    render::ContactSheetOptions options;
    options.tile_width = options.tile_height = 384;
    options.title = absl::StrCat(fs::path(args.positional[0]).filename().string(), ": ",
                                 skinning.num_parts(), " predicted parts");
    RIGLESS_ASSIGN_OR_RETURN(render::Image image, render::RenderContactSheet(rows, options));
    RIGLESS_RETURN_IF_ERROR(render::WritePng(image, out));
  } else {
    return absl::InvalidArgumentError("--out must end in .png or .ply, got '" + out + "'");
  }
  std::set<int> used(parts.begin(), parts.end());
  std::printf("%s: %d vertices, %zu of %u parts used; wrote %s\n", args.positional[0].c_str(),
              mesh.num_vertices(), used.size(), skinning.num_parts(), out.c_str());
  return absl::OkStatus();
}

// rigless info FILE: what the file holds.
absl::Status InfoFile(const std::string& path) {
  absl::StatusOr<std::string> text = DescribeAssetFile(path);
  if (!text.ok()) return absl::InvalidArgumentError(text.status().message());
  std::printf("%s", text->c_str());
  return absl::OkStatus();
}

absl::Status Health(const std::vector<std::string>& argv, bool info) {
  RIGLESS_ASSIGN_OR_RETURN(
      Args args,
      ParseArgs(argv, {"server", "token-file", "tls-ca", "tls-cert", "tls-key", "timeout"},
                {"help"}));
  if (info && !args.Has("help") && !args.Has("server") && args.positional.size() == 1) {
    return InfoFile(args.positional[0]);
  }
  if (args.Has("help") || !args.Has("server")) {
    std::cout << (info ? "usage: rigless info FILE          meshes, primitives, materials, "
                         "skeleton, clips\n"
                         "       rigless info --server ADDR  a server's model and limits\n"
                       : "usage: rigless health --server ADDR [--timeout SECONDS]\n"
                         "exit 0 iff the server's grpc.health.v1 status is SERVING\n");
    return args.Has("help") ? absl::OkStatus()
                            : absl::InvalidArgumentError(info ? "a FILE or --server is required"
                                                              : "--server is required");
  }
  RIGLESS_ASSIGN_OR_RETURN(Connection connection, Connect(args));
  if (info) {
    RIGLESS_ASSIGN_OR_RETURN(v1::ModelInfo model, connection.client->ModelInfo());
    std::printf("%s", model.DebugString().c_str());
    return absl::OkStatus();
  }
  double timeout = 5;
  if (args.Has("timeout") && (!absl::SimpleAtod(args.Get("timeout"), &timeout) || !(timeout > 0))) {
    return absl::InvalidArgumentError("--timeout must be a positive number of seconds");
  }
  RIGLESS_ASSIGN_OR_RETURN(
      std::string status,
      connection.client->Health(std::chrono::milliseconds(int64_t(timeout * 1000))));
  std::printf("%s\n", status.c_str());
  if (status != "SERVING") return absl::UnavailableError("server is " + status);
  return absl::OkStatus();
}

constexpr char kLoadUsage[] =
    "usage: rigless load --server ADDR [--streams C] [--rounds R] [--frames F] [--targets N]\n"
    "                    [--window W] [--source FILE --clip NAME] [--target FILE] [--json OUT]\n"
    "                    [--attempts A] [--token-file F] [--tls-ca F [--tls-cert F --tls-key F]]\n"
    "\n"
    "C concurrent workers (default 4), each with its own connection, run R streams one after\n"
    "the other (default 2) of F frames (default 60) of the source clip onto one of N distinct\n"
    "targets (default 8: the target mesh stretched by 1 % steps, so each has its own mesh id),\n"
    "worker w's stream r on target (w + r·C) mod N. W frames in flight per stream (default 1:\n"
    "latency is then one frame's round trip). Checks that every stream's frames arrive exactly\n"
    "once and in order, and reports frames/s, per-frame latency percentiles, resumes and the\n"
    "replicas that served. Exit 1 on any error or lost/duplicated frame. A attempts per call\n"
    "or broken stream (default 6; backoff from 50 ms, doubling, at most 2 s between tries).\n"
    "Defaults: source BCN_Epileptic.X 'Epileptisch', target Testwuson.X (assimp-testmodels).\n";

double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const double at = q * (values.size() - 1);
  const size_t lo = static_cast<size_t>(at);
  const size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (values[hi] - values[lo]) * (at - lo);
}

absl::Status LoadTest(const std::vector<std::string>& argv) {
  RIGLESS_ASSIGN_OR_RETURN(
      Args args,
      ParseArgs(argv,
                {"server", "streams", "rounds", "frames", "targets", "window", "source", "clip",
                 "target", "json", "token-file", "tls-ca", "tls-cert", "tls-key", "attempts"},
                {"help"}));
  if (args.Has("help")) {
    std::cout << kLoadUsage;
    return absl::OkStatus();
  }
  if (!args.Has("server")) return absl::InvalidArgumentError("--server is required");
  auto integer = [&](const std::string& name, int fallback, int lo, int hi) -> absl::StatusOr<int> {
    if (!args.Has(name)) return fallback;
    int v = 0;
    if (!absl::SimpleAtoi(args.Get(name), &v) || v < lo || v > hi) {
      return absl::InvalidArgumentError(absl::StrCat("--", name, " must be ", lo, "..", hi));
    }
    return v;
  };
  RIGLESS_ASSIGN_OR_RETURN(const int streams, integer("streams", 4, 1, 1024));
  RIGLESS_ASSIGN_OR_RETURN(const int rounds, integer("rounds", 2, 1, 100000));
  RIGLESS_ASSIGN_OR_RETURN(const int frames, integer("frames", 60, 1, 100000));
  RIGLESS_ASSIGN_OR_RETURN(const int targets, integer("targets", 8, 1, 10000));
  RIGLESS_ASSIGN_OR_RETURN(const int window, integer("window", 1, 1, 64));
  Args connect_args = args;
  connect_args.values["window"] = std::to_string(window);
  connect_args.switches.push_back("own-connection");

  Args source_args;
  source_args.values["source"] = args.Get("source", "/usr/share/assimp/models/X/BCN_Epileptic.X");
  source_args.values["clip"] = args.Get("clip", args.Has("source") ? "" : "Epileptisch");
  if (source_args.values["clip"].empty()) source_args.values.erase("clip");
  source_args.values["frames"] = std::to_string(frames);
  RIGLESS_ASSIGN_OR_RETURN(SourceMotion source, LoadSource(source_args));
  RIGLESS_ASSIGN_OR_RETURN(Mesh target_rest,
                           LoadRest(args.Get("target", "/usr/share/assimp/models/X/Testwuson.X")));
  RIGLESS_ASSIGN_OR_RETURN(MeshRef source_ref, Client::PrepareMesh(source.rest, "load source"));
  std::vector<MeshRef> target_refs;
  for (int t = 0; t < targets; ++t) {
    Mesh stretched = target_rest;
    stretched.vertices.col(1) *= 1.0f + 0.01f * t;
    RIGLESS_ASSIGN_OR_RETURN(MeshRef ref,
                             Client::PrepareMesh(stretched, absl::StrCat("load target ", t)));
    target_refs.push_back(std::move(ref));
  }

  struct WorkerResult {
    std::vector<double> latencies_ms;
    uint64_t frames = 0, resumes = 0, reuploads = 0, out_of_order = 0, streams_done = 0;
    std::map<std::string, uint64_t> streams_by_replica;
    std::vector<std::string> errors;
  };
  std::vector<WorkerResult> results(streams);
  const Clock::time_point start = Clock::now();
  std::vector<std::thread> workers;
  for (int w = 0; w < streams; ++w) {
    workers.emplace_back([&, w] {
      WorkerResult& r = results[w];
      absl::StatusOr<Connection> connection = Connect(connect_args);
      if (!connection.ok()) {
        r.errors.push_back(std::string(connection.status().message()));
        return;
      }
      for (int round = 0; round < rounds; ++round) {
        // Concurrent workers on different targets at any moment (as many as there are).
        const MeshRef& target = target_refs[(w + round * streams) % targets];
        std::vector<Clock::time_point> sent(frames);
        std::mutex sent_mutex;
        uint64_t expected = 0;
        StreamStats stats;
        v1::TransferOptions options;
        absl::Status status = connection->client->Stream(
            source_ref, target,
            {static_cast<uint64_t>(frames),
             [&](uint64_t i) -> absl::StatusOr<Vertices> {
               std::lock_guard<std::mutex> lock(sent_mutex);
               sent[i] = Clock::now();
               return source.frames[i];
             }},
            options,
            [&](uint64_t i, Vertices) {
              Clock::time_point at;
              {
                std::lock_guard<std::mutex> lock(sent_mutex);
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
    total.out_of_order += r.out_of_order;
    total.streams_done += r.streams_done;
    for (const auto& [replica, n] : r.streams_by_replica) total.streams_by_replica[replica] += n;
    total.errors.insert(total.errors.end(), r.errors.begin(), r.errors.end());
  }
  const double p50 = Percentile(total.latencies_ms, 0.5), p90 = Percentile(total.latencies_ms, 0.9),
               p99 = Percentile(total.latencies_ms, 0.99);
  std::printf(
      "load: %d streams x %d rounds x %d frames, %d targets: %llu frames in %.2f s = %.1f "
      "frames/s; latency p50 %.1f ms, p90 %.1f ms, p99 %.1f ms; %llu resumes, %llu "
      "re-uploads, %llu out-of-order/lost, %zu errors\n",
      streams, rounds, frames, targets, static_cast<unsigned long long>(total.frames), seconds,
      total.frames / seconds, p50, p90, p99, static_cast<unsigned long long>(total.resumes),
      static_cast<unsigned long long>(total.reuploads),
      static_cast<unsigned long long>(total.out_of_order), total.errors.size());
  for (const auto& [replica, n] : total.streams_by_replica) {
    std::printf("  replica %s: %llu stream calls\n", replica.c_str(),
                static_cast<unsigned long long>(n));
  }
  for (const std::string& e : total.errors) std::printf("  error: %s\n", e.c_str());
  if (args.Has("json")) {
    std::ofstream out(args.Get("json"));
    out << "{\"streams\":" << streams << ",\"rounds\":" << rounds
        << ",\"frames_per_stream\":" << frames << ",\"targets\":" << targets
        << ",\"frames\":" << total.frames << ",\"seconds\":" << seconds
        << ",\"frames_per_second\":" << total.frames / seconds << ",\"latency_ms\":{\"p50\":" << p50
        << ",\"p90\":" << p90 << ",\"p99\":" << p99 << "},\"resumes\":" << total.resumes
        << ",\"reuploads\":" << total.reuploads << ",\"out_of_order\":" << total.out_of_order
        << ",\"errors\":" << total.errors.size() << ",\"streams_by_replica\":{";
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

}  // namespace
}  // namespace rigless::cli

int main(int argc, char** argv) {
  using namespace rigless::cli;
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    std::cout << kUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string command = argv[1];
  if (command == "--version" || command == "version") {
    std::cout << "rigless " << rigless::kVersion << "\n";
    return 0;
  }
  const std::vector<std::string> rest(argv + 2, argv + argc);
  if (command == "serve") return rigless::server::RunServerProcess("rigless serve", rest);
  absl::Status status;
  if (command == "retarget") {
    status = Retarget(rest);
  } else if (command == "skinning") {
    status = Skinning(rest);
  } else if (command == "load") {
    status = LoadTest(rest);
  } else if (command == "health" || command == "info") {
    status = Health(rest, command == "info");
  } else {
    std::cerr << "rigless: unknown command '" << command << "'\n\n" << kUsage;
    return 2;
  }
  if (!status.ok()) {
    std::cerr << "rigless " << command << ": " << status.message() << "\n";
    // Exit codes (kUsage): 2 for usage and input errors, 1 for everything else.
    const absl::StatusCode code = status.code();
    return code == absl::StatusCode::kInvalidArgument || code == absl::StatusCode::kNotFound ||
                   code == absl::StatusCode::kFailedPrecondition
               ? 2
               : 1;
  }
  return 0;
}

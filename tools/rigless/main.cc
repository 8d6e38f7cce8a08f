// rigless: the command line of the service.
//
//   rigless retarget --source walk.glb [--clip NAME] --target mesh.obj --out result.glb
//   rigless skinning MESH --out parts.png|parts.ply
//   rigless serve [server flags]          (the server; same flags as rigless-server)
//   rigless health --server ADDR          (exit 0 iff SERVING: container health checks)
//   rigless info --server ADDR            (model and limits of a server)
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
#include "core/base/status_macros.h"
#include "core/io/character.h"
#include "core/io/gltf_writer.h"
#include "core/io/mesh_io.h"
#include "core/io/read_file.h"
#include "core/render/contact_sheet.h"
#include "core/render/palette.h"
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
    "  info       print a server's model and limits\n"
    "  load       a load generator: concurrent streams over many targets, frames/s and\n"
    "             latency percentiles\n"
    "\n"
    "`rigless COMMAND --help` explains each.\n";

constexpr char kRetargetUsage[] =
    "usage: rigless retarget --source FILE_OR_DIR [--clip NAME] --target FILE --out OUT\n"
    "                        [--sheet PNG] [--fps F | --frames N] [--server ADDR] [options]\n"
    "\n"
    "  --source FILE     a skinned, animated character assimp reads (glTF/GLB, FBX, X, DAE, ...)\n"
    "  --source DIR      or a folder of posed OBJ/PLY frames (sorted by name), all with the\n"
    "                    vertex order of --source-rest (default: the first frame)\n"
    "  --source-rest F   rest mesh of a frame folder\n"
    "  --clip NAME       clip of an animated source (default: its first clip)\n"
    "  --fps F           frames per second sampled from the clip (default 30)\n"
    "  --frames N        or exactly N frames evenly over the clip\n"
    "  --target FILE     the character to pose: a mesh (OBJ, PLY, OFF, STL) or any file\n"
    "                    assimp reads (its rest mesh)\n"
    "  --out OUT.glb     a glTF binary: the target with one morph target per frame and an\n"
    "                    animation playing them (Blender, three.js, any glTF viewer)\n"
    "  --out DIR         or one OBJ per frame (frame_0000.obj, ...) in target vertex order\n"
    "  --sheet PNG       also a contact sheet: source frames above, results below\n"
    "  --server ADDR     a rigless server (host:port); default: an in-process server with\n"
    "                    --model (default models/default/model.safetensors)\n"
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
  ASSIGN_OR_RETURN(Character character, LoadCharacter(path));
  return std::move(character.rest);
}

// A file named on the command line: unreadable is a usage error (exit code 2).
absl::StatusOr<std::string> ReadText(const std::string& path, const std::string& what) {
  absl::StatusOr<std::string> bytes = ReadFileBytes(path, what);
  if (!bytes.ok()) return absl::InvalidArgumentError(bytes.status().message());
  return bytes;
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
    local.model = args.Get("model", "models/default/model.safetensors");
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
    ASSIGN_OR_RETURN(std::string token, ReadText(args.Get("token-file"), "token file"));
    options.auth_token = std::string(absl::StripAsciiWhitespace(token));
  }
  if (args.Has("tls-ca") || args.Has("tls-cert")) {
    options.tls = true;
    if (args.Has("tls-ca")) {
      ASSIGN_OR_RETURN(options.tls_root_ca, ReadText(args.Get("tls-ca"), "TLS CA"));
    }
    if (args.Has("tls-cert")) {
      ASSIGN_OR_RETURN(options.tls_client_cert, ReadText(args.Get("tls-cert"), "TLS certificate"));
      ASSIGN_OR_RETURN(options.tls_client_key, ReadText(args.Get("tls-key"), "TLS key"));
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
  ASSIGN_OR_RETURN(c.client, Client::Create(options));
  return c;
}

// The source motion: rest mesh plus frames, from a character clip or a frame folder.
struct SourceMotion {
  Mesh rest;
  std::vector<Vertices> frames;
  std::string description;
};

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
      ASSIGN_OR_RETURN(motion.rest, ReadMesh(args.Get("source-rest")));
    } else {
      ASSIGN_OR_RETURN(motion.rest, ReadMesh(files.front()));
    }
    for (size_t i = 0; i < files.size(); ++i) {
      ASSIGN_OR_RETURN(Mesh frame, ReadMesh(files[i]));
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
  ASSIGN_OR_RETURN(Character character, LoadCharacter(path));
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
  int count = 0;
  if (args.Has("frames")) {
    if (!absl::SimpleAtoi(args.Get("frames"), &count) || count < 1 || count > 100000) {
      return absl::InvalidArgumentError("--frames must be 1..100000, got '" + args.Get("frames") +
                                        "'");
    }
  } else {
    double fps = 30;
    if (args.Has("fps") && (!absl::SimpleAtod(args.Get("fps"), &fps) || fps <= 0 || fps > 1000)) {
      return absl::InvalidArgumentError("--fps must be in (0, 1000], got '" + args.Get("fps") +
                                        "'");
    }
    count = std::max(1, static_cast<int>(c.duration_s * fps) + 1);
  }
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
  ASSIGN_OR_RETURN(render::Image sheet, render::RenderContactSheet(rows, options));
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

absl::Status Retarget(const std::vector<std::string>& argv) {
  ASSIGN_OR_RETURN(Args args, ParseArgs(argv,
                                        {"source", "source-rest", "clip", "fps", "frames", "target",
                                         "out", "sheet", "server", "model", "refine", "smoothing",
                                         "token-file", "tls-ca", "tls-cert", "tls-key"},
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
  v1::TransferOptions options;
  RETURN_IF_ERROR(TransferOptionsFromArgs(args, &options));
  ASSIGN_OR_RETURN(SourceMotion source, LoadSource(args));
  ASSIGN_OR_RETURN(Mesh target, LoadRest(args.Get("target")));
  ASSIGN_OR_RETURN(Connection connection, Connect(args));

  ASSIGN_OR_RETURN(MeshRef source_ref, Client::PrepareMesh(source.rest, args.Get("source")));
  ASSIGN_OR_RETURN(MeshRef target_ref, Client::PrepareMesh(target, args.Get("target")));
  const Clock::time_point upload_start = Clock::now();
  ASSIGN_OR_RETURN(int uploaded,
                   connection.client->EnsureMeshes({&source_ref, &target_ref}, target_ref.id));
  std::fprintf(stderr,
               "%s: %d of 2 meshes uploaded (%zu + %zu Draco bytes) and prepared in %.2f s\n",
               connection.local ? "in-process server" : args.Get("server").c_str(), uploaded,
               source_ref.draco.size(), target_ref.draco.size(),
               std::chrono::duration<double>(Clock::now() - upload_start).count());

  std::vector<Vertices> results(source.frames.size());
  Progress progress(results.size());
  const Clock::time_point start = Clock::now();
  StreamStats stats;
  RETURN_IF_ERROR(connection.client->Stream(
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

  const std::string out = args.Get("out");
  if (Lower(fs::path(out).extension().string()) == ".glb") {
    AnimatedMeshOptions glb;
    glb.name = fs::path(args.Get("target")).stem().string();
    if (args.Has("fps") && (!absl::SimpleAtod(args.Get("fps"), &glb.frames_per_second) ||
                            !(glb.frames_per_second > 0))) {
      return absl::InvalidArgumentError("--fps must be a positive number");
    }
    RETURN_IF_ERROR(WriteAnimatedGlb(out, target, results, glb));
    std::printf("wrote %s (%zu frames as morph targets)\n", out.c_str(), results.size());
  } else {
    std::error_code error;
    fs::create_directories(out, error);
    if (error) return absl::InvalidArgumentError("cannot create folder " + out);
    for (size_t i = 0; i < results.size(); ++i) {
      RETURN_IF_ERROR(WriteMesh(fs::path(out) / absl::StrFormat("frame_%04d.obj", i),
                                Mesh{results[i], target.faces}));
    }
    std::printf("wrote %zu OBJ frames to %s\n", results.size(), out.c_str());
  }
  if (args.Has("sheet")) {
    RETURN_IF_ERROR(WriteSheet(args.Get("sheet"), source, target, results,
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
  ASSIGN_OR_RETURN(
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
  ASSIGN_OR_RETURN(Mesh mesh, LoadRest(args.positional[0]));
  ASSIGN_OR_RETURN(Connection connection, Connect(args));
  ASSIGN_OR_RETURN(MeshRef ref, Client::PrepareMesh(mesh, args.positional[0]));
  ASSIGN_OR_RETURN(v1::GetSkinningResponse skinning, connection.client->Skinning(ref));
  std::vector<int> parts(skinning.dominant_part().begin(), skinning.dominant_part().end());
  const std::vector<render::Rgb8> colors = render::PartColors(parts);
  const std::string out = args.Get("out");
  const std::string ext = Lower(fs::path(out).extension().string());
  if (ext == ".ply") {
    RETURN_IF_ERROR(WriteColoredPly(out, mesh, colors));
  } else if (ext == ".png") {
    std::vector<std::vector<render::SheetTile>> rows = {
        {{&mesh, colors, render::View::kFront, "front", 0},
         {&mesh, colors, render::View::kSide, "side", 0},
         {&mesh, colors, render::View::kBack, "back", 0}}};
    render::ContactSheetOptions options;
    options.tile_width = options.tile_height = 384;
    options.title = absl::StrCat(fs::path(args.positional[0]).filename().string(), ": ",
                                 skinning.num_parts(), " predicted parts");
    ASSIGN_OR_RETURN(render::Image image, render::RenderContactSheet(rows, options));
    RETURN_IF_ERROR(render::WritePng(image, out));
  } else {
    return absl::InvalidArgumentError("--out must end in .png or .ply, got '" + out + "'");
  }
  std::set<int> used(parts.begin(), parts.end());
  std::printf("%s: %d vertices, %zu of %u parts used; wrote %s\n", args.positional[0].c_str(),
              mesh.num_vertices(), used.size(), skinning.num_parts(), out.c_str());
  return absl::OkStatus();
}

absl::Status Health(const std::vector<std::string>& argv, bool info) {
  ASSIGN_OR_RETURN(
      Args args,
      ParseArgs(argv, {"server", "token-file", "tls-ca", "tls-cert", "tls-key", "timeout"},
                {"help"}));
  if (args.Has("help") || !args.Has("server")) {
    std::cout << (info ? "usage: rigless info --server ADDR\n"
                       : "usage: rigless health --server ADDR [--timeout SECONDS]\n"
                         "exit 0 iff the server's grpc.health.v1 status is SERVING\n");
    return args.Has("help") ? absl::OkStatus() : absl::InvalidArgumentError("--server is required");
  }
  ASSIGN_OR_RETURN(Connection connection, Connect(args));
  if (info) {
    ASSIGN_OR_RETURN(v1::ModelInfo model, connection.client->ModelInfo());
    std::printf("%s", model.DebugString().c_str());
    return absl::OkStatus();
  }
  double timeout = 5;
  if (args.Has("timeout") && (!absl::SimpleAtod(args.Get("timeout"), &timeout) || !(timeout > 0))) {
    return absl::InvalidArgumentError("--timeout must be a positive number of seconds");
  }
  ASSIGN_OR_RETURN(std::string status,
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
  ASSIGN_OR_RETURN(Args args, ParseArgs(argv,
                                        {"server", "streams", "rounds", "frames", "targets",
                                         "window", "source", "clip", "target", "json", "token-file",
                                         "tls-ca", "tls-cert", "tls-key", "attempts"},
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
  ASSIGN_OR_RETURN(const int streams, integer("streams", 4, 1, 1024));
  ASSIGN_OR_RETURN(const int rounds, integer("rounds", 2, 1, 100000));
  ASSIGN_OR_RETURN(const int frames, integer("frames", 60, 1, 100000));
  ASSIGN_OR_RETURN(const int targets, integer("targets", 8, 1, 10000));
  ASSIGN_OR_RETURN(const int window, integer("window", 1, 1, 64));
  Args connect_args = args;
  connect_args.values["window"] = std::to_string(window);
  connect_args.switches.push_back("own-connection");

  Args source_args;
  source_args.values["source"] = args.Get("source", "/usr/share/assimp/models/X/BCN_Epileptic.X");
  source_args.values["clip"] = args.Get("clip", args.Has("source") ? "" : "Epileptisch");
  if (source_args.values["clip"].empty()) source_args.values.erase("clip");
  source_args.values["frames"] = std::to_string(frames);
  ASSIGN_OR_RETURN(SourceMotion source, LoadSource(source_args));
  ASSIGN_OR_RETURN(Mesh target_rest,
                   LoadRest(args.Get("target", "/usr/share/assimp/models/X/Testwuson.X")));
  ASSIGN_OR_RETURN(MeshRef source_ref, Client::PrepareMesh(source.rest, "load source"));
  std::vector<MeshRef> target_refs;
  for (int t = 0; t < targets; ++t) {
    Mesh stretched = target_rest;
    stretched.vertices.col(1) *= 1.0f + 0.01f * t;
    ASSIGN_OR_RETURN(MeshRef ref, Client::PrepareMesh(stretched, absl::StrCat("load target ", t)));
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
    return status.code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
  }
  return 0;
}

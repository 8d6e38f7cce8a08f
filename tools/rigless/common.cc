#include "tools/rigless/common.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "core/base/read_file.h"
#include "core/base/status_macros.h"
#include "core/io/bvh.h"
#include "core/io/bvh_body.h"
#include "core/io/character.h"
#include "core/io/mesh_io.h"
#include "server/log.h"

namespace rigless::tool {
namespace {

namespace fs = std::filesystem;

// A file named on the command line: unreadable is a usage error (exit code 2).
absl::StatusOr<std::string> ReadText(const std::string& path, const std::string& what) {
  absl::StatusOr<std::string> bytes = ReadFileBytes(path, what);
  if (!bytes.ok()) return absl::InvalidArgumentError(bytes.status().message());
  return bytes;
}

// How many frames to sample over `duration_s` seconds: --frames N, or --fps (default 30).
int FrameCount(const SourceFlags& flags, double duration_s, double* fps) {
  *fps = flags.fps;
  if (flags.frames > 0) {
    if (!flags.fps_given && flags.frames > 1 && duration_s > 0) {
      *fps = (flags.frames - 1) / duration_s;
    }
    return flags.frames;
  }
  return std::max(1, static_cast<int>(duration_s * *fps) + 1);
}

// A BVH file as a source: the body of its skeleton (core/io/bvh_body.h) in its motion.
absl::StatusOr<SourceMotion> LoadBvhSource(const SourceFlags& flags, const fs::path& path) {
  absl::StatusOr<BvhMotion> bvh = ReadBvh(path);
  if (!bvh.ok()) return absl::InvalidArgumentError(bvh.status().message());
  RIGLESS_ASSIGN_OR_RETURN(BvhBody body, BuildBvhBody(*bvh));
  const double duration = (bvh->num_frames() - 1) * bvh->frame_time;
  SourceMotion motion;
  const int count = FrameCount(flags, duration, &motion.fps);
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

}  // namespace

absl::StatusOr<Mesh> LoadRest(const fs::path& path) {
  if (IsMeshFile(path)) return ReadMesh(path);
  RIGLESS_ASSIGN_OR_RETURN(Character character, LoadCharacter(path));
  return std::move(character.rest);
}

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

absl::StatusOr<SourceMotion> LoadSource(const SourceFlags& flags) {
  const fs::path path = flags.source;
  SourceMotion motion;
  if (fs::is_directory(path)) {
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(path)) {
      if (entry.is_regular_file() && IsMeshFile(entry.path())) files.push_back(entry.path());
    }
    std::sort(files.begin(), files.end());
    if (files.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(path.string(), " holds no OBJ/PLY frames"));
    }
    if (!flags.source_rest.empty()) {
      RIGLESS_ASSIGN_OR_RETURN(motion.rest, ReadMesh(flags.source_rest));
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
  if (absl::AsciiStrToLower(path.extension().string()) == ".bvh") return LoadBvhSource(flags, path);
  RIGLESS_ASSIGN_OR_RETURN(Character character, LoadCharacter(path));
  if (character.clips.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(path.string(), " has no animation clips"));
  }
  int clip = 0;
  if (!flags.clip.empty()) {
    clip = FindClip(character, flags.clip);
    if (clip < 0) {
      std::string names;
      for (const auto& c : character.clips)
        absl::StrAppend(&names, names.empty() ? "" : ", ", c.name);
      return absl::NotFoundError(
          absl::StrCat(path.string(), " has no clip '", flags.clip, "'; its clips: ", names));
    }
  }
  const AnimationClip& c = character.clips[clip];
  const int count = FrameCount(flags, c.duration_s, &motion.fps);
  for (int f = 0; f < count; ++f) {
    const double t = c.start_s + (count == 1 ? 0.0 : c.duration_s * f / (count - 1));
    motion.frames.push_back(PoseAtTime(character, clip, t));
  }
  motion.rest = std::move(character.rest);
  motion.description = absl::StrCat(path.filename().string(), " '", c.name, "'");
  return motion;
}

void AddConnectionFlags(CLI::App& app, ConnectionFlags* flags, bool model) {
  app.add_option("--server", flags->server,
                 "a rigless server (host:port); default: an in-process server with --model");
  if (model) {
    app.add_option("--model", flags->model,
                   "weights of the in-process server (default: the shipped model, "
                   "share/rigless/models/default beside the installed binary, or models/default "
                   "in the source tree)")
        ->capture_default_str();
  }
  app.add_option("--token-file", flags->token_file, "bearer token for the server");
  app.add_option("--tls-ca", flags->tls_ca, "TLS: PEM file of the CA of the server certificate");
  app.add_option("--tls-cert", flags->tls_cert, "mTLS: PEM client certificate (with --tls-key)")
      ->needs(app.add_option("--tls-key", flags->tls_key, "mTLS: PEM key of --tls-cert"));
}

absl::StatusOr<Connection> Connect(const ConnectionFlags& flags) {
  Connection c;
  ClientOptions options;
  if (!flags.server.empty()) {
    options.address = flags.server;
  } else {
    server::ServerOptions local;
    local.listen = "127.0.0.1:0";
    local.metrics_listen = "";
    local.model = flags.model;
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
  if (!flags.token_file.empty()) {
    RIGLESS_ASSIGN_OR_RETURN(std::string token, ReadText(flags.token_file, "token file"));
    options.auth_token = std::string(absl::StripAsciiWhitespace(token));
  }
  if (!flags.tls_ca.empty() || !flags.tls_cert.empty()) {
    options.tls = true;
    if (!flags.tls_ca.empty()) {
      RIGLESS_ASSIGN_OR_RETURN(options.tls_root_ca, ReadText(flags.tls_ca, "TLS CA"));
    }
    if (!flags.tls_cert.empty()) {
      RIGLESS_ASSIGN_OR_RETURN(options.tls_client_cert,
                               ReadText(flags.tls_cert, "TLS certificate"));
      RIGLESS_ASSIGN_OR_RETURN(options.tls_client_key, ReadText(flags.tls_key, "TLS key"));
    }
  }
  options.window = flags.window;
  options.max_attempts = flags.attempts;
  options.own_connection = flags.own_connection;
  RIGLESS_ASSIGN_OR_RETURN(c.client, Client::Create(options));
  return c;
}

void AddSourceFlags(CLI::App& app, SourceFlags* flags) {
  app.add_option("--source-rest", flags->source_rest,
                 "rest mesh of a frame folder (default: its first frame)");
  app.add_option("--clip", flags->clip, "clip of an animated source (default: its first clip)");
  app.add_option_function<double>(
         "--fps",
         [flags](double fps) {
           flags->fps = fps;
           flags->fps_given = true;
         },
         "frames per second sampled from the clip or BVH")
      ->default_str(absl::StrCat(flags->fps))
      ->check(CLI::PositiveNumber & CLI::Range(0.0, 1000.0));
  app.add_option("--frames", flags->frames, "or exactly N frames evenly over the clip or BVH")
      ->check(CLI::Range(1, 100000));
}

}  // namespace rigless::tool

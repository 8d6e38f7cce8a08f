// What the rigless CLI and the load benchmark (bench/load_bench.cc) share: reaching a server
// (or starting one in process) and loading a source motion, each with the CLI11 flags that
// configure it.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "cli/cli.h"
#include "client/client.h"
#include "core/geometry/mesh.h"
#include "server/server.h"

namespace rigless::tool {

// The rest mesh of a plain mesh or of a character file.
absl::StatusOr<Mesh> LoadRest(const std::filesystem::path& path);

// The shipped model: $RIGLESS_MODEL, else share/rigless beside the installed binary, else
// the source tree the binary was built in, else models/default under the working folder.
std::string DefaultModel();

struct ConnectionFlags {
  std::string server;  // host:port; empty: an in-process server with `model`
  std::string model = DefaultModel();
  std::string token_file;
  std::string tls_ca;
  std::string tls_cert;
  std::string tls_key;
  int window = ClientOptions().window;
  int attempts = ClientOptions().max_attempts;
  bool own_connection = false;
};

// --server, --token-file, --tls-ca, --tls-cert, --tls-key; --model with `model`.
void AddConnectionFlags(CLI::App& app, ConnectionFlags* flags, bool model);

// The server to talk to: --server, or an in-process one that lives as long as this.
struct Connection {
  std::unique_ptr<server::RiglessServer> local;
  std::unique_ptr<Client> client;
};

// Errors: InvalidArgument for an unreadable token or TLS file (a usage error), the in-process
// server's start error, the client's.
absl::StatusOr<Connection> Connect(const ConnectionFlags& flags);

struct SourceFlags {
  std::string source;       // a character file, a BVH file or a folder of posed meshes
  std::string source_rest;  // rest mesh of a frame folder (default: its first frame)
  std::string clip;         // empty: the first clip
  double fps = 30;
  bool fps_given = false;
  int frames = 0;  // 0: every 1/fps seconds over the clip
};

// --source-rest, --clip, --fps, --frames (--source is the caller's: required or defaulted).
void AddSourceFlags(CLI::App& app, SourceFlags* flags);

// The source motion: rest mesh plus frames, from a character clip, a BVH body or a frame
// folder.
struct SourceMotion {
  Mesh rest;
  std::vector<Vertices> frames;
  std::string description;
  double fps = 30;  // rate of `frames`
};

// Errors: InvalidArgument or NotFound for a source that cannot be read, has no clip of that
// name or frames of the wrong size (usage errors).
absl::StatusOr<SourceMotion> LoadSource(const SourceFlags& flags);

}  // namespace rigless::tool

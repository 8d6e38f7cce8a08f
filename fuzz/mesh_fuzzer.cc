// OpenMesh-based mesh import as the CLI runs it: `rigless retarget --target knight.obj`,
// `--source FRAMES_DIR` (OBJ/PLY/OFF/STL frames), `rigless skinning mesh.ply` all call
// ReadMesh (core/io/mesh_io.h) on a file, and the client then Draco-encodes the rest
// mesh for upload (EncodeDraco), which the server decodes (DecodeDraco).
//
// Input: the first byte picks the format (kMeshFormats, byte % 4), the rest is the
// file's content. ReadMesh takes a path, and OpenMesh's readers choose their stream vs
// file handling (binary PLY/STL/OFF detection) from the file itself, so the fuzzer writes
// the bytes to a file in a private temporary folder (on /dev/shm when there is one) and
// calls the real ReadMesh: a from-memory variant would not exercise the same code.
//
// Invariants checked beyond "no crash":
//   * ReadMesh success => at least one vertex and one face, every index in [0, N);
//   * EncodeDraco success => its bytes decode (DecodeDraco) to the same vertex count and
//     the same faces (draco_codec.h's order-preserving round trip).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "core/codec/draco_codec.h"
#include "core/io/mesh_io.h"
#include "fuzz/fuzz_util.h"

namespace {

namespace fs = std::filesystem;

// A folder of this process's own, removed at exit.
const fs::path& ScratchDir() {
  static const fs::path* dir = [] {
    std::error_code ec;
    fs::path base =
        fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
    auto* path = new fs::path(base / ("rigless-mesh-fuzz-" + std::to_string(getpid())));
    fs::create_directories(*path, ec);
    FUZZ_CHECK(!ec, "cannot create %s: %s", path->c_str(), ec.message().c_str());
    std::atexit([] {
      std::error_code ignored;
      fs::remove_all(*dir, ignored);
    });
    return path;
  }();
  return *dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  rigless::fuzz::FuzzReader in(data, size);
  const char* ext = rigless::fuzz::kMeshFormats[in.U8() % rigless::fuzz::kNumMeshFormats];
  const std::string_view content = in.Rest();
  const fs::path path = ScratchDir() / (std::string("input.") + ext);
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    FUZZ_CHECK(out.good(), "cannot write %s", path.c_str());
  }
  absl::StatusOr<rigless::Mesh> mesh = rigless::ReadMesh(path);
  if (!mesh.ok()) return 0;

  const int n = mesh->num_vertices();
  FUZZ_CHECK(n > 0 && mesh->num_faces() > 0, "%s: ReadMesh returned %d vertices, %d faces", ext, n,
             mesh->num_faces());
  for (int f = 0; f < mesh->num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int v = mesh->faces(f, c);
      FUZZ_CHECK(v >= 0 && v < n, "%s: face %d corner %d is %d, outside [0, %d)", ext, f, c, v, n);
    }
  }

  // What the CLI does next with a target or source rest mesh: encode it for upload.
  absl::StatusOr<std::string> draco = rigless::EncodeDraco(*mesh);
  if (!draco.ok()) return 0;
  absl::StatusOr<rigless::Mesh> decoded = rigless::DecodeDraco(*draco);
  FUZZ_CHECK(decoded.ok(), "%s: EncodeDraco's bytes do not decode: %s", ext,
             std::string(decoded.status().message()).c_str());
  FUZZ_CHECK(decoded->num_vertices() == n && decoded->faces == mesh->faces,
             "%s: Draco round trip changed the mesh (%d/%d vertices, %d/%d faces)", ext,
             decoded->num_vertices(), n, decoded->num_faces(), mesh->num_faces());
  return 0;
}

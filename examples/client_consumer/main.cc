// rigless_client_example ADDR: connects to a rigless server, prints its model, transfers a
// leaning box onto a taller box, then streams the lean as part transforms (posed here, by the
// client library's LBS) — the smallest complete use of rigless::Client.
#include <cstdio>
#include <string>

#include "client/client.h"

namespace {

rigless::Mesh Box(float height) {
  rigless::Mesh box;
  box.vertices.resize(8, 3);
  for (int i = 0; i < 8; ++i) {
    box.vertices.row(i) << float(i & 1), height * float((i >> 1) & 1), 0.4f * float((i >> 2) & 1);
  }
  box.faces.resize(12, 3);
  box.faces << 0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4, 2, 6, 3, 3, 6, 7, 0, 4, 2, 2,
      4, 6, 1, 3, 5, 3, 7, 5;
  return box;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s HOST:PORT\n", argv[0]);
    return 2;
  }
  rigless::ClientOptions options;
  options.address = argv[1];
  auto client = rigless::Client::Create(options);
  if (!client.ok()) return std::fprintf(stderr, "%s\n", client.status().ToString().c_str()), 1;
  auto info = (*client)->ModelInfo();
  if (!info.ok()) return std::fprintf(stderr, "%s\n", info.status().ToString().c_str()), 1;
  std::printf("server %s, weights %s, %u parts\n", info->server_version().c_str(),
              info->weights_sha256().substr(0, 12).c_str(), info->num_parts());

  auto source = rigless::Client::EncodeMesh(Box(2), "source box");
  auto target = rigless::Client::EncodeMesh(Box(3), "target box");
  if (!source.ok() || !target.ok()) return 1;
  rigless::Vertices posed = source->mesh.vertices;
  posed.col(0).array() += 0.3f * posed.col(1).array();  // lean
  auto result = (*client)->Transfer(*source, posed, *target);
  if (!result.ok()) return std::fprintf(stderr, "%s\n", result.status().ToString().c_str()), 1;
  std::printf("transferred: %ld target vertices, top corner at (%.3f, %.3f, %.3f)\n",
              static_cast<long>(result->rows()), (*result)(3, 0), (*result)(3, 1), (*result)(3, 2));

  rigless::v1::TransferOptions by_transforms;
  by_transforms.set_output(rigless::v1::FRAME_OUTPUT_PART_TRANSFORMS);
  rigless::Vertices streamed;
  rigless::StreamStats stats;
  absl::Status status = (*client)->Stream(
      *source, *target, {1, [&](uint64_t) -> absl::StatusOr<rigless::Vertices> { return posed; }},
      by_transforms,
      [&](uint64_t, rigless::Vertices v) {
        streamed = std::move(v);
        return absl::OkStatus();
      },
      &stats);
  if (!status.ok()) return std::fprintf(stderr, "%s\n", status.ToString().c_str()), 1;
  const float apart = (streamed - *result).cwiseAbs().maxCoeff();
  std::printf("streamed as part transforms (%llu bytes, skin %llu bytes): %.2g from the vertices\n",
              static_cast<unsigned long long>(stats.bytes_received),
              static_cast<unsigned long long>(stats.skin_bytes), apart);
  // Each within 1e-4 of the target's height (3) of the server's result.
  return result->allFinite() && apart <= 6e-4f ? 0 : 1;
}

// The service end to end in one process: a RiglessServer on 127.0.0.1 with the tiny
// model, driven through rigless::Client (what users call) and through the raw stub
// (to send what a well-behaved client never would).
#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <numeric>
#include <sstream>
#include <thread>
#include <vector>

#include "client/client.h"
#include "core/codec/content_hash.h"
#include "core/codec/draco_codec.h"
#include "core/codec/frame_codec.h"
#include "core/skinning/rotation.h"
#include "rigless/v1/rigless.grpc.pb.h"
#include "server/server.h"
#include "tests/testing/preparation_gate.h"
#include "tests/testing/shared_assets.h"
#include "tests/testing/test_meshes.h"
#include "wire/wire.h"

namespace rigless::server {
namespace {

ServerOptions TestOptions() {
  ServerOptions options;
  options.listen = "127.0.0.1:0";
  options.metrics_listen = "127.0.0.1:0";
  options.model = (testing::RepoDir() / "models/tiny/model.safetensors").string();
  options.threads = 2;
  options.grace = std::chrono::milliseconds(2000);
  options.service.replica = "test-replica";
  return options;
}

std::unique_ptr<RiglessServer> StartServer(const ServerOptions& options = TestOptions()) {
  absl::StatusOr<std::unique_ptr<RiglessServer>> server = RiglessServer::Start(options);
  EXPECT_TRUE(server.ok()) << server.status();
  return server.ok() ? *std::move(server) : nullptr;
}

std::unique_ptr<Client> Connect(const RiglessServer& server, ClientOptions options = {}) {
  options.address = server.address();
  options.backoff = std::chrono::milliseconds(5);
  absl::StatusOr<std::unique_ptr<Client>> client = Client::Create(options);
  EXPECT_TRUE(client.ok()) << client.status();
  return *std::move(client);
}

float Height(const Mesh& m) { return m.vertices.col(1).maxCoeff() - m.vertices.col(1).minCoeff(); }

struct Fixture {
  MeshRef source = *Client::EncodeMesh(testing::StickFigure(2), "stick figure");
  MeshRef target = *Client::EncodeMesh(testing::Jittered(testing::StickFigure(2), 0.002f, 3),
                                       "jittered stick figure");
};

// UploadMesh through the raw stub, the bytes in one chunk: what a client sends, right or wrong
// (an id that is not the bytes' hash, bytes that are not Draco).
grpc::Status RawUpload(v1::Retarget::Stub& stub, const std::string& id, const std::string& bytes,
                       const std::string& name, v1::UploadMeshResponse* response,
                       std::chrono::milliseconds deadline = std::chrono::seconds(60)) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + deadline);
  auto writer = stub.UploadMesh(&context, response);
  v1::UploadMeshRequest header;
  header.mutable_header()->set_mesh_id(id);
  header.mutable_header()->set_total_bytes(bytes.size());
  header.mutable_header()->set_name(name);
  writer->Write(header);
  v1::UploadMeshRequest chunk;
  chunk.set_chunk(bytes);
  writer->Write(chunk);
  writer->WritesDone();
  return writer->Finish();
}

// What core computes for the same (decoded) meshes, the reference of the service.
Vertices Reference(const RiglessServer& server, const MeshRef& source, const Vertices& posed,
                   const MeshRef& target) {
  auto src = *server.service().retargeter().PrepareMesh(source.mesh, "s");
  auto tgt = *server.service().retargeter().PrepareMesh(target.mesh, "t");
  return *server.service().retargeter().RetargetFrame(*src, posed, *tgt);
}

// GET `path` from the metrics port; the whole answer, status line included.
std::string HttpGet(int port, const std::string& path) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    close(fd);
    return "";
  }
  // HTTP/1.0: the server closes the connection after its answer, which ends the read loop.
  const std::string request = "GET " + path + " HTTP/1.0\r\n\r\n";
  (void)!write(fd, request.data(), request.size());
  std::string response;
  char buffer[4096];
  for (ssize_t n; (n = read(fd, buffer, sizeof(buffer))) > 0;) response.append(buffer, n);
  close(fd);
  return response;
}

std::string Scrape(int port) { return HttpGet(port, "/metrics"); }

double MetricValue(const std::string& text, const std::string& series) {
  const size_t at = text.find("\n" + series + " ");
  if (at == std::string::npos) return -1;
  return std::stod(text.substr(at + series.size() + 2));
}

TEST(ServiceTest, TransferMatchesCoreWithinTheWireQuantisation) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  Fixture f;
  const Vertices posed = testing::BendUpperHalf(f.source.mesh, 0.6f);
  absl::StatusOr<Vertices> result = client->Transfer(f.source, posed, f.target);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->rows(), f.target.mesh.num_vertices());
  const Vertices expected = Reference(*server, f.source, posed, f.target);
  // 16-bit source and result quantisation, each in a box ~2x the mesh: ≲ 1e-4 of the height.
  EXPECT_LT((*result - expected).cwiseAbs().maxCoeff(), 2e-4f * Height(f.target.mesh));
  EXPECT_GT((*result - f.target.mesh.vertices).cwiseAbs().maxCoeff(), 0.01f * Height(f.target.mesh))
      << "the target did not move";
}

// 0, 1, ..., n - 1: the frame indices a stream of n frames delivers, in order.
std::vector<uint64_t> FrameIndices(int n) {
  std::vector<uint64_t> indices(n);
  std::iota(indices.begin(), indices.end(), uint64_t{0});
  return indices;
}

TEST(ServiceTest, StreamDeliversEveryFrameInOrderAndHitsTheCache) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  Fixture f;
  const int frames = 12;
  std::vector<uint64_t> seen;
  std::vector<Vertices> results;
  StreamStats stats;
  absl::Status status = client->Stream(
      f.source, f.target,
      {frames,
       [&](uint64_t i) -> absl::StatusOr<Vertices> {
         return testing::BendUpperHalf(f.source.mesh, 0.05f * i);
       }},
      {},
      [&](uint64_t i, Vertices v) {
        seen.push_back(i);
        results.push_back(std::move(v));
        return absl::OkStatus();
      },
      &stats);
  ASSERT_TRUE(status.ok()) << status;
  EXPECT_EQ(seen, FrameIndices(frames));  // every frame, once, in order
  EXPECT_EQ(stats.resumes, 0u);
  EXPECT_EQ(stats.replicas, std::vector<std::string>{"test-replica"});
  const Vertices expected =
      Reference(*server, f.source, testing::BendUpperHalf(f.source.mesh, 0.05f * 7), f.target);
  EXPECT_LT((results[7] - expected).cwiseAbs().maxCoeff(), 2e-4f * Height(f.target.mesh));
  // Delta-coded results of a smooth motion: well under 6 bytes per vertex (3 × uint16).
  const double bytes_per_vertex =
      static_cast<double>(stats.bytes_received) / (frames * f.target.mesh.num_vertices());
  EXPECT_LT(bytes_per_vertex, 4.0);
  std::printf("stream: %.2f result bytes/vertex/frame, %.2f source bytes/vertex/frame\n",
              bytes_per_vertex,
              static_cast<double>(stats.bytes_sent) / (frames * f.source.mesh.num_vertices()));
  // Both meshes were prepared once, at upload; the stream's lookups were hits.
  const MeshCacheStats cache = server->cache().stats();
  EXPECT_EQ(cache.builds, 2u);
  EXPECT_GE(cache.hits, 2u);
}

// Source frames quantised with a step (ClientOptions.source_max_error_of_height) and
// results at the default 1e-4 of the height, with linear prediction on both sides.
TEST(ServiceTest, StreamWithStepCodingsOnBothSides) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  ClientOptions options;
  options.address = server->address();
  options.source_max_error_of_height = 1e-4;
  auto client = *Client::Create(options);
  Fixture f;
  const int frames = 10;
  std::vector<Vertices> results;
  StreamStats stats;
  const auto pose = [&](uint64_t i) { return testing::BendUpperHalf(f.source.mesh, 0.05f * i); };
  absl::Status status = client->Stream(
      f.source, f.target, {frames, [&](uint64_t i) -> absl::StatusOr<Vertices> { return pose(i); }},
      {},
      [&](uint64_t, Vertices v) {
        results.push_back(std::move(v));
        return absl::OkStatus();
      },
      &stats);
  ASSERT_TRUE(status.ok()) << status;
  ASSERT_EQ(results.size(), static_cast<size_t>(frames));
  const double height = Height(f.target.mesh);
  for (const int i : {2, 9}) {
    const Vertices expected = Reference(*server, f.source, pose(i), f.target);
    // Source error 1e-4 of the source's height moves the result a little; the result's
    // own quantisation adds at most 1e-4 of the target's height.
    EXPECT_LT((results[i] - expected).cwiseAbs().maxCoeff(), 3e-4 * height) << i;
  }
  std::printf("stream (step codings): %.2f result bytes/vertex/frame, %.2f source\n",
              static_cast<double>(stats.bytes_received) / (frames * f.target.mesh.num_vertices()),
              static_cast<double>(stats.bytes_sent) / (frames * f.source.mesh.num_vertices()));
  // A Transfer decodes with the coding the response reports.
  absl::StatusOr<Vertices> one = client->Transfer(f.source, pose(4), f.target);
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_LT((*one - Reference(*server, f.source, pose(4), f.target)).cwiseAbs().maxCoeff(),
            3e-4 * height);
  ClientOptions bad = options;
  bad.source_max_error_of_height = -1;
  EXPECT_FALSE(Client::Create(bad).ok());
}

// The transforms stream against the vertex stream of the same frames: each is within the
// output error bound (1e-4 of the target's height, the default) of core's result, so they
// agree within twice that; the per-frame bytes do not depend on the target's vertex count.
// The target is large enough (~40k vertices) that its skin comes in several chunks.
TEST(ServiceTest, PartTransformsStreamPosesLikeTheVertexStream) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  const MeshRef source = *Client::EncodeMesh(testing::StickFigure(2), "stick figure");
  const MeshRef target = *Client::EncodeMesh(
      testing::Torus(280, 140, 0.6f, 0.25f, Eigen::Vector3f(0, 0.9f, 0)), "dense torus");
  const int frames = 6;
  const auto pose = [&](uint64_t i) { return testing::BendUpperHalf(source.mesh, 0.1f * i); };
  const auto run = [&](v1::FrameOutput output, float smoothing, std::vector<Vertices>* results,
                       StreamStats* stats) {
    v1::TransferOptions options;
    options.set_output(output);
    options.set_temporal_smoothing(smoothing);
    return client->Stream(
        source, target, {frames, [&](uint64_t i) -> absl::StatusOr<Vertices> { return pose(i); }},
        options,
        [&](uint64_t, Vertices v) {
          results->push_back(std::move(v));
          return absl::OkStatus();
        },
        stats);
  };
  std::vector<Vertices> by_vertices, by_transforms;
  StreamStats vertex_stats, transform_stats;
  // Smoothing: a per-stream state both modes must apply alike.
  ASSERT_TRUE(run(v1::FRAME_OUTPUT_VERTICES, 0.5f, &by_vertices, &vertex_stats).ok());
  absl::Status status =
      run(v1::FRAME_OUTPUT_PART_TRANSFORMS, 0.5f, &by_transforms, &transform_stats);
  ASSERT_TRUE(status.ok()) << status;
  ASSERT_EQ(by_transforms.size(), static_cast<size_t>(frames));
  const double height = Height(target.mesh);
  double worst = 0;
  for (int i = 0; i < frames; ++i) {
    ASSERT_EQ(by_transforms[i].rows(), target.mesh.num_vertices());
    worst = std::max(
        worst, static_cast<double>((by_transforms[i] - by_vertices[i]).cwiseAbs().maxCoeff()));
  }
  EXPECT_LE(worst, 2e-4 * height + 1e-6);
  EXPECT_GT((by_transforms.back() - target.mesh.vertices).cwiseAbs().maxCoeff(), 0.01 * height)
      << "the target did not move";
  // Without smoothing, frame 3 of a new stream is core's RetargetFrame within the bound.
  std::vector<Vertices> plain;
  StreamStats plain_stats;
  ASSERT_TRUE(run(v1::FRAME_OUTPUT_PART_TRANSFORMS, 0, &plain, &plain_stats).ok());
  EXPECT_LE((plain[3] - Reference(*server, source, pose(3), target)).cwiseAbs().maxCoeff(),
            1e-4 * height + 1e-6);
  // The skin came once per call, in more than one 1 MiB chunk; a frame is a few hundred bytes.
  const int n = target.mesh.num_vertices();
  EXPECT_GT(transform_stats.skin_bytes, uint64_t{1} << 20);
  EXPECT_GE(transform_stats.skin_bytes, static_cast<uint64_t>(n) * (12 + 8 * 5));
  EXPECT_EQ(vertex_stats.skin_bytes, 0u);
  const double per_frame = static_cast<double>(transform_stats.bytes_received) / frames;
  EXPECT_LT(per_frame, 2000);
  EXPECT_LT(per_frame * 20, static_cast<double>(vertex_stats.bytes_received) / frames);
  std::printf(
      "%d-vertex target: %.0f bytes/frame as part transforms (skin %llu bytes once), "
      "%.0f as vertices; max difference %.2e of the height\n",
      n, per_frame, static_cast<unsigned long long>(transform_stats.skin_bytes),
      static_cast<double>(vertex_stats.bytes_received) / frames, worst / height);
}

// StreamPartMotion hands over what Stream poses: the skin and each frame's transforms, which
// pose to Stream's vertices exactly (the same kernel on the same inputs).
TEST(ServiceTest, StreamPartMotionHandsOverWhatStreamPoses) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  Fixture f;
  const int frames = 5;
  const FrameSource source{frames, [&](uint64_t i) -> absl::StatusOr<Vertices> {
                             return testing::BendUpperHalf(f.source.mesh, 0.1f * i);
                           }};
  v1::TransferOptions options;
  options.set_output(v1::FRAME_OUTPUT_PART_TRANSFORMS);
  std::vector<Vertices> posed;
  ASSERT_TRUE(client
                  ->Stream(f.source, f.target, source, options,
                           [&](uint64_t, Vertices v) {
                             posed.push_back(std::move(v));
                             return absl::OkStatus();
                           })
                  .ok());
  std::vector<uint64_t> seen;
  StreamStats stats;
  absl::Status status = client->StreamPartMotion(
      f.source, f.target, source, {},  // the output is set by StreamPartMotion
      [&](uint64_t i, const wire::TargetSkin& skin, PartTransforms t) -> absl::Status {
        seen.push_back(i);
        EXPECT_EQ(t.num_parts(), skin.weights.num_parts);
        EXPECT_EQ(skin.rest.rows(), f.target.mesh.num_vertices());
        absl::StatusOr<Vertices> v = skin.Pose(t);
        if (!v.ok()) return v.status();
        EXPECT_EQ(*v, posed[i]) << "frame " << i;
        return absl::OkStatus();
      },
      &stats);
  ASSERT_TRUE(status.ok()) << status;
  EXPECT_EQ(seen, FrameIndices(frames));
  EXPECT_GT(stats.skin_bytes, 0u);
}

TEST(ServiceTest, ReuploadsAfterTheCacheWasCleared) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  Fixture f;
  ASSERT_TRUE(client->Transfer(f.source, f.source.mesh.vertices, f.target).ok());
  server->cache().Clear();
  EXPECT_FALSE(server->cache().Contains(f.target.id));
  absl::StatusOr<Vertices> again = client->Transfer(f.source, f.source.mesh.vertices, f.target);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(server->cache().stats().builds, 4u);  // both rebuilt from fresh uploads
}

TEST(ServiceTest, SkinningAndModelInfo) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  Fixture f;
  absl::StatusOr<v1::GetSkinningResponse> skinning = client->Skinning(f.target);
  ASSERT_TRUE(skinning.ok()) << skinning.status();
  EXPECT_EQ(skinning->vertex_count(), static_cast<uint32_t>(f.target.mesh.num_vertices()));
  EXPECT_EQ(skinning->weights_size(),
            static_cast<int>(skinning->vertex_count() * skinning->top_k()));
  EXPECT_EQ(skinning->dominant_part_size(), static_cast<int>(skinning->vertex_count()));
  float row = 0;
  for (uint32_t j = 0; j < skinning->top_k(); ++j) row += skinning->weights(static_cast<int>(j));
  EXPECT_NEAR(row, 1.0f, 1e-4f);
  absl::StatusOr<v1::ModelInfo> info = client->ModelInfo();
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->weights_sha256().size(), 64u);
  EXPECT_EQ(info->num_parts(),
            static_cast<uint32_t>(server->service().retargeter().network().num_parts()));
  EXPECT_EQ(info->replica(), "test-replica");
}

// ---------------------------------------------------------------------------------------
// Bad input: every case gets a precise error and the server keeps serving.

class BadInputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerOptions options = TestOptions();
    options.mesh_limits.max_vertices = 5000;
    options.service.max_frames_per_stream = 5;
    server_ = StartServer(options);
    ASSERT_NE(server_, nullptr);
    channel_ = grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials());
    stub_ = v1::Retarget::NewStub(channel_);
    client_ = Connect(*server_);
    ASSERT_TRUE(client_->EnsureMeshes({&f_.source, &f_.target}, f_.target.id).ok());
  }
  void TearDown() override {
    // Whatever happened, the server still answers a good request.
    ASSERT_TRUE(client_->Transfer(f_.source, f_.source.mesh.vertices, f_.target).ok());
  }

  grpc::Status Upload(const std::string& id, const std::string& bytes, v1::UploadMeshResponse* r) {
    return RawUpload(*stub_, id, bytes, "bad.obj", r);
  }

  v1::StreamTransferRequest Header() {
    v1::StreamTransferRequest request;
    request.mutable_header()->set_source_mesh_id(f_.source.id);
    request.mutable_header()->set_target_mesh_id(f_.target.id);
    return request;
  }

  v1::StreamTransferRequest RawFrame(uint64_t index, const Vertices& v) {
    v1::StreamTransferRequest request;
    request.mutable_frame()->set_index(index);
    v1::EncodedPositions* p = request.mutable_frame()->mutable_positions();
    p->set_encoding(v1::POSITION_ENCODING_RAW_FLOAT32);
    p->set_vertex_count(static_cast<uint32_t>(v.rows()));
    p->set_data(std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float)));
    return request;
  }

  // Runs a stream of `messages`, reads until the end, returns the final status.
  grpc::Status RunStream(const std::vector<v1::StreamTransferRequest>& messages, int* frames_back) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    auto call = stub_->StreamTransfer(&context);
    for (const auto& m : messages) call->Write(m);
    call->WritesDone();
    v1::StreamTransferResponse response;
    *frames_back = 0;
    while (call->Read(&response)) *frames_back += response.has_frame() ? 1 : 0;
    return call->Finish();
  }

  static v1::ErrorDetail DetailOf(const grpc::Status& s) {
    v1::ErrorDetail detail;
    EXPECT_TRUE(wire::ErrorDetailOf(s, &detail)) << s.error_message();
    return detail;
  }

  Fixture f_;
  std::unique_ptr<RiglessServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Retarget::Stub> stub_;
  std::unique_ptr<Client> client_;
};

TEST_F(BadInputTest, HashMismatchIsRejected) {
  v1::UploadMeshResponse response;
  const std::string wrong_id = Sha256Hex("something else");
  grpc::Status s = Upload(wrong_id, f_.source.draco, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(DetailOf(s).reason(), "HASH_MISMATCH");
  EXPECT_NE(s.error_message().find("'bad.obj'"), std::string::npos) << s.error_message();
  EXPECT_FALSE(server_->cache().Contains(wrong_id));
}

TEST_F(BadInputTest, MalformedDracoIsRejected) {
  const std::string garbage = "DRACO but not really a mesh";
  v1::UploadMeshResponse response;
  grpc::Status s = Upload(Sha256Hex(garbage), garbage, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(DetailOf(s).reason(), "INVALID_MESH");
}

TEST_F(BadInputTest, OversizeMeshIsRejected) {
  const MeshRef big = *Client::EncodeMesh(testing::Icosphere(5, Eigen::Vector3f::Zero(), 1), "big");
  ASSERT_GT(big.mesh.num_vertices(), 5000);
  v1::UploadMeshResponse response;
  grpc::Status s = Upload(big.id, big.draco, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("at most 5000"), std::string::npos) << s.error_message();
}

TEST_F(BadInputTest, UploadEndingEarlyIsRejected) {
  grpc::ClientContext context;
  v1::UploadMeshResponse response;
  auto writer = stub_->UploadMesh(&context, &response);
  v1::UploadMeshRequest header;
  header.mutable_header()->set_mesh_id(Sha256Hex("abc"));
  header.mutable_header()->set_total_bytes(100);
  writer->Write(header);
  v1::UploadMeshRequest chunk;
  chunk.set_chunk("abc");
  writer->Write(chunk);
  writer->WritesDone();
  grpc::Status s = writer->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("ended after 3 of 100 bytes"), std::string::npos)
      << s.error_message();
}

TEST_F(BadInputTest, UnknownHashIsNotFoundNamingIt) {
  const std::string unknown = Sha256Hex("never uploaded");
  v1::TransferRequest request;
  request.set_source_mesh_id(unknown);
  request.set_target_mesh_id(f_.target.id);
  request.mutable_source_positions()->set_vertex_count(1);
  grpc::ClientContext context;
  v1::TransferResponse response;
  grpc::Status s = stub_->Transfer(&context, request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND);
  const v1::ErrorDetail detail = DetailOf(s);
  EXPECT_EQ(detail.reason(), "MESH_NOT_FOUND");
  ASSERT_EQ(detail.missing_mesh_ids_size(), 1);
  EXPECT_EQ(detail.missing_mesh_ids(0), unknown);
  EXPECT_NE(s.error_message().find(unknown), std::string::npos);
}

TEST_F(BadInputTest, MalformedMeshIdIsInvalid) {
  v1::HasMeshesRequest request;
  request.add_mesh_ids("not-a-hash");
  grpc::ClientContext context;
  v1::HasMeshesResponse response;
  grpc::Status s = stub_->HasMeshes(&context, request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(DetailOf(s).field(), "mesh_ids[0]");
}

TEST_F(BadInputTest, WrongVertexCountInAFrame) {
  Vertices short_frame = f_.source.mesh.vertices.topRows(f_.source.mesh.num_vertices() - 1);
  int back = 0;
  grpc::Status s =
      RunStream({Header(), RawFrame(0, f_.source.mesh.vertices), RawFrame(1, short_frame)}, &back);
  EXPECT_EQ(back, 1);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  const v1::ErrorDetail detail = DetailOf(s);
  EXPECT_EQ(detail.reason(), "INVALID_FRAME");
  EXPECT_EQ(detail.frame_index(), 1u);
  EXPECT_NE(s.error_message().find("frame 1 has " + std::to_string(short_frame.rows()) +
                                   " vertices; source mesh " + f_.source.id.substr(0, 12) +
                                   " has " + std::to_string(f_.source.mesh.num_vertices())),
            std::string::npos)
      << s.error_message();
  EXPECT_EQ(s.error_message().find("mesh mesh"), std::string::npos) << s.error_message();
}

// The output coding: unset resolves to a step of 1e-4 of the target's height, reported in
// StreamStarted and the Transfer response; bad bounds and unresolved source bounds are
// rejected naming the field.
TEST_F(BadInputTest, OutputCodingIsResolvedFromTheErrorBound) {
  const auto started = [&](const v1::StreamTransferRequest& header, v1::FrameCoding* coding) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    auto call = stub_->StreamTransfer(&context);
    call->Write(header);
    call->WritesDone();
    v1::StreamTransferResponse response;
    while (call->Read(&response)) {
      if (response.has_started()) *coding = response.started().target_coding();
    }
    return call->Finish();
  };
  const double height = wire::MeshHeight(f_.target.mesh.vertices);
  const QuantizationBox box = BoxAround(f_.target.mesh.vertices);
  v1::FrameCoding coding;
  ASSERT_TRUE(started(Header(), &coding).ok());
  EXPECT_FLOAT_EQ(coding.max_error_of_height(), 1e-4f);
  EXPECT_EQ(coding.step(), StepForMaxError(static_cast<double>(1e-4f) * height, box));
  EXPECT_LE(coding.step() / 2, 1e-4 * height);
  EXPECT_TRUE(coding.delta());
  EXPECT_TRUE(coding.deflate());

  v1::StreamTransferRequest bits = Header();
  bits.mutable_header()->mutable_options()->mutable_output_coding()->set_bits(14);
  ASSERT_TRUE(started(bits, &coding).ok());
  EXPECT_EQ(coding.bits(), 14u);
  EXPECT_EQ(coding.step(), 0);

  v1::StreamTransferRequest coarse = Header();
  coarse.mutable_header()->mutable_options()->mutable_output_coding()->set_max_error_of_height(
      0.5f);
  grpc::Status s = started(coarse, &coding);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(DetailOf(s).field(), "options.output_coding");
  EXPECT_NE(s.error_message().find("max_error_of_height is 0.5"), std::string::npos)
      << s.error_message();
  v1::StreamTransferRequest fine = Header();
  fine.mutable_header()->mutable_options()->mutable_output_coding()->set_step(1e-12f);
  s = started(fine, &coding);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("FrameCodecOptions.step is"), std::string::npos)
      << s.error_message();

  v1::StreamTransferRequest source = Header();
  source.mutable_header()->mutable_source_coding()->set_max_error_of_height(1e-4f);
  s = started(source, &coding);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(DetailOf(s).field(), "header.source_coding");

  // Transfer reports the coding it used.
  v1::TransferRequest request;
  request.set_source_mesh_id(f_.source.id);
  request.set_target_mesh_id(f_.target.id);
  v1::EncodedPositions* p = request.mutable_source_positions();
  const Vertices& v = f_.source.mesh.vertices;
  p->set_encoding(v1::POSITION_ENCODING_RAW_FLOAT32);
  p->set_vertex_count(static_cast<uint32_t>(v.rows()));
  p->set_data(std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float)));
  grpc::ClientContext context;
  v1::TransferResponse response;
  ASSERT_TRUE(stub_->Transfer(&context, request, &response).ok());
  EXPECT_EQ(response.target_coding().step(),
            StepForMaxError(static_cast<double>(1e-4f) * height, box));
  EXPECT_FALSE(response.target_coding().delta());
}

TEST_F(BadInputTest, PartTransformsAreAStreamOutputAndUnknownOutputsAreRefused) {
  v1::TransferOptions options;
  options.set_output(v1::FRAME_OUTPUT_PART_TRANSFORMS);
  absl::StatusOr<Vertices> one =
      client_->Transfer(f_.source, f_.source.mesh.vertices, f_.target, options);
  ASSERT_FALSE(one.ok());
  EXPECT_EQ(one.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(one.status().message().find("is for StreamTransfer"), std::string::npos)
      << one.status();
  ASSERT_TRUE(ErrorDetailOf(one.status()).has_value());
  EXPECT_EQ(ErrorDetailOf(one.status())->field(), "options.output");

  v1::StreamTransferRequest header = Header();
  header.mutable_header()->mutable_options()->set_output(static_cast<v1::FrameOutput>(7));
  int back = 0;
  grpc::Status s = RunStream({header, RawFrame(0, f_.source.mesh.vertices)}, &back);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("options.output is 7"), std::string::npos) << s.error_message();
}

TEST_F(BadInputTest, NonFiniteFrame) {
  Vertices v = f_.source.mesh.vertices;
  v(17, 1) = std::numeric_limits<float>::quiet_NaN();
  int back = 0;
  grpc::Status s = RunStream({Header(), RawFrame(0, v)}, &back);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("vertex 17"), std::string::npos) << s.error_message();
}

// What rigless::Client returns for a server's refusal keeps the server's ErrorDetail
// (ErrorDetailOf), so bindings (the Python package) can hand reason, field and frame on;
// errors the client makes itself carry none.
TEST_F(BadInputTest, ClientErrorsKeepTheServersErrorDetail) {
  std::vector<Vertices> frames(3, f_.source.mesh.vertices);
  frames[1](17, 1) = 1e31f;
  const absl::Status status =
      client_->Stream(f_.source, f_.target, {frames.size(), [&](uint64_t i) { return frames[i]; }},
                      {}, [](uint64_t, Vertices) { return absl::OkStatus(); });
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  const std::optional<v1::ErrorDetail> detail = ErrorDetailOf(status);
  ASSERT_TRUE(detail.has_value()) << status;
  EXPECT_EQ(detail->reason(), "INVALID_FRAME");
  EXPECT_EQ(detail->frame_index(), 1u);

  v1::TransferOptions options;
  options.set_refine_iterations(51);
  const absl::StatusOr<Vertices> refused =
      client_->Transfer(f_.source, f_.source.mesh.vertices, f_.target, options);
  ASSERT_FALSE(refused.ok());
  ASSERT_TRUE(ErrorDetailOf(refused.status()).has_value()) << refused.status();
  EXPECT_EQ(ErrorDetailOf(refused.status())->field(), "options.refine_iterations");

  EXPECT_FALSE(ErrorDetailOf(absl::InvalidArgumentError("made by the client")).has_value());
  EXPECT_FALSE(ErrorDetailOf(absl::OkStatus()).has_value());
}

// Frames are held to the bound of uploaded meshes (MeshLimits::max_abs_coordinate, 1e8):
// a 1e31 coordinate used to be transferred (OK, a target vertex at 5e30) and 3e38 failed
// with an internal-sounding message.
TEST_F(BadInputTest, FrameCoordinateBeyondTheMeshBoundIsRefusedNamingFrameAndVertex) {
  for (const float huge : {1e31f, 3e38f, -2e8f}) {
    Vertices v = f_.source.mesh.vertices;
    v(17, 1) = huge;
    int back = 0;
    grpc::Status s =
        RunStream({Header(), RawFrame(0, f_.source.mesh.vertices), RawFrame(1, v)}, &back);
    EXPECT_EQ(back, 1) << huge;
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << huge;
    const v1::ErrorDetail detail = DetailOf(s);
    EXPECT_EQ(detail.reason(), "INVALID_FRAME");
    EXPECT_EQ(detail.frame_index(), 1u);
    for (const char* part : {"frame 1", "vertex 17 has y coordinate", "max_abs_coordinate"}) {
      EXPECT_NE(s.error_message().find(part), std::string::npos) << s.error_message();
    }
  }
  // A quantised frame decodes inside its box, and a box may be as large as the client
  // says: the bound applies to what it decodes to.
  const QuantizationBox box{Eigen::Vector3f::Constant(-4e31f), Eigen::Vector3f::Constant(4e31f)};
  FrameCodecOptions coding;
  coding.bits = 16;
  coding.delta = false;
  FrameEncoder encoder = *FrameEncoder::Create(box, coding);
  Vertices far = f_.source.mesh.vertices;
  far(3, 0) = 1e31f;
  v1::StreamTransferRequest header = Header();
  wire::BoxToProto(box, header.mutable_header()->mutable_source_box());
  wire::CodingToProto(coding, header.mutable_header()->mutable_source_coding());
  v1::StreamTransferRequest frame;
  frame.mutable_frame()->set_index(0);
  wire::FrameToProto(*encoder.Encode(far), frame.mutable_frame()->mutable_positions());
  ASSERT_NE(frame.frame().positions().encoding(), v1::POSITION_ENCODING_RAW_FLOAT32);
  int back = 0;
  grpc::Status s = RunStream({header, frame}, &back);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  EXPECT_NE(s.error_message().find("frame 0"), std::string::npos) << s.error_message();
  EXPECT_NE(s.error_message().find("max_abs_coordinate"), std::string::npos) << s.error_message();
}

// Refusals and failures are logged at warning with reason, code, mesh and client.
// A mesh with a fin (a third face on an edge of a sphere) over the proxy's face budget: the
// upload answer counts the face the proxy left out, and the log says so once, in words; none
// of OpenMesh's own output reaches stderr.
TEST_F(BadInputTest, FacesTheProxyLeavesOutAreReportedOnceInWords) {
  Mesh finned = testing::Icosphere(4, Eigen::Vector3f(0, 1, 0), 0.8f);
  const int n = finned.num_vertices(), faces = finned.num_faces();
  finned.vertices.conservativeResize(n + 1, 3);
  finned.vertices.row(n) << 0, 2.5f, 0;
  finned.faces.conservativeResize(faces + 1, 3);
  finned.faces.row(faces) << finned.faces(0, 0), finned.faces(0, 1), n;
  const MeshRef ref = *Client::EncodeMesh(finned, "finned sphere");
  ::testing::internal::CaptureStderr();
  v1::UploadMeshResponse response;
  grpc::Status upload = Upload(ref.id, ref.draco, &response);
  const std::string log = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(upload.ok()) << upload.error_message();
  EXPECT_GE(response.proxy_faces_left_out(), 1u);
  EXPECT_EQ(log.find("PolyMeshT"), std::string::npos) << log;
  const size_t at = log.find("\"event\":\"mesh_faces_left_out\"");
  ASSERT_NE(at, std::string::npos) << log;
  EXPECT_EQ(log.find("\"event\":\"mesh_faces_left_out\"", at + 1), std::string::npos) << log;
  EXPECT_NE(log.find("their vertices take the weights of the surface nearest them"),
            std::string::npos)
      << log;
}

TEST_F(BadInputTest, RefusalsAreLoggedWithReasonCodeMeshAndClient) {
  ::testing::internal::CaptureStderr();
  v1::UploadMeshResponse response;
  grpc::Status upload = Upload(Sha256Hex("something else"), f_.source.draco, &response);
  Vertices v = f_.source.mesh.vertices;
  v(2, 0) = std::numeric_limits<float>::infinity();
  int back = 0;
  grpc::Status stream = RunStream({Header(), RawFrame(0, v)}, &back);
  // The stream's line is written when gRPC tears the call down, just after the client saw
  // its status.
  std::string log;
  for (int i = 0; i < 200; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (server_->service().calls_in_flight() == 0) break;
  }
  log = ::testing::internal::GetCapturedStderr();
  ASSERT_FALSE(upload.ok());
  ASSERT_FALSE(stream.ok());
  auto line_of = [&](const std::string& event) {
    std::istringstream lines(log);
    for (std::string line; std::getline(lines, line);) {
      if (line.find("\"event\":\"" + event + "\"") != std::string::npos) return line;
    }
    return std::string();
  };
  const std::string refused = line_of("upload_failed");
  ASSERT_FALSE(refused.empty()) << log;
  for (const std::string part :
       {"\"level\":\"warning\"", "\"code\":\"INVALID_ARGUMENT\"", "\"reason\":\"HASH_MISMATCH\"",
        "'bad.obj'", "\"client\":\"ipv4:127.0.0.1:"}) {
    EXPECT_NE(refused.find(part), std::string::npos) << part << " in " << refused;
  }
  const std::string failed = line_of("stream_done");
  ASSERT_FALSE(failed.empty()) << log;
  for (const std::string& part : std::vector<std::string>{
           "\"level\":\"warning\"", "\"reason\":\"INVALID_FRAME\"", "vertex 2 has a non-finite x",
           f_.source.id.substr(0, 12), "\"client\":\"ipv4:127.0.0.1:"}) {
    EXPECT_NE(failed.find(part), std::string::npos) << part << " in " << failed;
  }
}

TEST_F(BadInputTest, DuplicateAndOutOfOrderFrames) {
  const Vertices& v = f_.source.mesh.vertices;
  int back = 0;
  grpc::Status dup = RunStream({Header(), RawFrame(0, v), RawFrame(0, v)}, &back);
  EXPECT_EQ(dup.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(DetailOf(dup).reason(), "FRAME_OUT_OF_ORDER");
  EXPECT_NE(dup.error_message().find("duplicate"), std::string::npos);
  grpc::Status skip = RunStream({Header(), RawFrame(0, v), RawFrame(2, v)}, &back);
  EXPECT_EQ(DetailOf(skip).last_frame_index(), 1u);
  EXPECT_NE(skip.error_message().find("skipped"), std::string::npos);
}

TEST_F(BadInputTest, FramesBeforeTheHeaderAndTooManyFrames) {
  int back = 0;
  grpc::Status no_header = RunStream({RawFrame(0, f_.source.mesh.vertices)}, &back);
  EXPECT_EQ(no_header.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  std::vector<v1::StreamTransferRequest> many = {Header()};
  for (int i = 0; i < 6; ++i) many.push_back(RawFrame(i, f_.source.mesh.vertices));
  grpc::Status limit = RunStream(many, &back);
  EXPECT_EQ(back, 5);
  EXPECT_EQ(limit.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(DetailOf(limit).limit(), 5u);
}

TEST_F(BadInputTest, CancelledStreamFreesItsSlot) {
  {
    grpc::ClientContext context;
    auto call = stub_->StreamTransfer(&context);
    call->Write(Header());
    v1::StreamTransferResponse started;
    ASSERT_TRUE(call->Read(&started));
    EXPECT_EQ(server_->service().streams_in_flight(), 1);
    context.TryCancel();
    call->Finish();
  }
  for (int i = 0; i < 100 && server_->service().streams_in_flight() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(server_->service().streams_in_flight(), 0);
}

TEST(ServiceAuthTest, BearerTokenIsRequired) {
  ServerOptions options = TestOptions();
  options.service.auth_token = "open sesame";
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);
  ClientOptions anonymous;
  anonymous.max_attempts = 1;
  absl::StatusOr<v1::ModelInfo> denied = Connect(*server, anonymous)->ModelInfo();
  ASSERT_FALSE(denied.ok());
  EXPECT_EQ(denied.status().code(), absl::StatusCode::kUnauthenticated);
  ClientOptions wrong;
  wrong.auth_token = "open sesamf";
  EXPECT_FALSE(Connect(*server, wrong)->ModelInfo().ok());
  ClientOptions right;
  right.auth_token = "open sesame";
  EXPECT_TRUE(Connect(*server, right)->ModelInfo().ok());
}

TEST(ServiceMetricsTest, ScrapedValuesMoveAsRequestsAreServed) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  ASSERT_GT(server->metrics_port(), 0);
  const std::string before = Scrape(server->metrics_port());
  ASSERT_NE(before.find("200 OK"), std::string::npos) << before;
  EXPECT_EQ(MetricValue(before, "rigless_frames_total"), 0);
  auto client = Connect(*server);
  Fixture f;
  ASSERT_TRUE(
      client
          ->Stream(
              f.source, f.target,
              {3, [&](uint64_t) -> absl::StatusOr<Vertices> { return f.source.mesh.vertices; }}, {},
              [](uint64_t, Vertices) { return absl::OkStatus(); })
          .ok());
  // The client sees the stream's status before the server's reactor is torn down (which is
  // when the in-flight gauge drops): wait for that instead of racing it.
  std::string after = Scrape(server->metrics_port());
  for (int i = 0; i < 200 && MetricValue(after, "rigless_streams_in_flight") != 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    after = Scrape(server->metrics_port());
  }
  EXPECT_EQ(MetricValue(after, "rigless_frames_total"), 3);
  EXPECT_EQ(MetricValue(after, "rigless_requests_total{code=\"OK\",method=\"StreamTransfer\"}"), 1);
  EXPECT_EQ(MetricValue(after, "rigless_requests_total{code=\"OK\",method=\"UploadMesh\"}"), 2);
  EXPECT_EQ(MetricValue(after, "rigless_stage_seconds_count{stage=\"encoder\"}"), 3);
  EXPECT_EQ(MetricValue(after, "rigless_stage_seconds_count{stage=\"prepare\"}"), 2);
  EXPECT_EQ(MetricValue(after, "rigless_stage_seconds_count{stage=\"decode\"}"), 2 + 3);
  EXPECT_GT(MetricValue(after, "rigless_received_bytes_total"), 0);
  EXPECT_GT(MetricValue(after, "rigless_cache_bytes{kind=\"prepared\"}"), 0);
  EXPECT_EQ(MetricValue(after, "rigless_streams_in_flight"), 0);
  EXPECT_NE(after.find("rigless_model_info{"), std::string::npos);
  // End-to-end latency per method, preparations, and buckets for slow preparations.
  EXPECT_EQ(MetricValue(after, "rigless_request_seconds_count{method=\"StreamTransfer\"}"), 1);
  EXPECT_EQ(MetricValue(after, "rigless_request_seconds_count{method=\"UploadMesh\"}"), 2);
  EXPECT_EQ(MetricValue(after, "rigless_prepare_total{result=\"ok\"}"), 2);
  EXPECT_EQ(MetricValue(after, "rigless_prepare_seconds_count"), 2);
  EXPECT_EQ(MetricValue(after, "rigless_prepare_queue_length"), 0);
  EXPECT_EQ(MetricValue(after, "rigless_stage_seconds_bucket{stage=\"prepare\",le=\"300\"}"), 2);
  EXPECT_EQ(MetricValue(after, "rigless_prepare_seconds_bucket{le=\"600\"}"), 2);
  // The process, in the standard names.
  EXPECT_GT(MetricValue(after, "process_resident_memory_bytes"), 1 << 20);
  EXPECT_GT(MetricValue(after, "process_cpu_seconds_total"), 0);
  EXPECT_GT(MetricValue(after, "process_open_fds"), 3);
  const double started = MetricValue(after, "process_start_time_seconds");
  const double now =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  EXPECT_LE(started, now + 1);
  EXPECT_GT(started, now - 24 * 3600) << "not this process's start";
  // Liveness and readiness are gRPC health's (docs/service.md): the metrics port serves
  // /metrics only.
  EXPECT_NE(HttpGet(server->metrics_port(), "/healthz").find(" 404 "), std::string::npos);
}

TEST(ServiceShutdownTest, InFlightStreamDrainsBeforeExit) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  Fixture f;
  std::atomic<int> delivered{0};
  std::thread stopper;
  absl::Status status = client->Stream(
      f.source, f.target,
      {20, [&](uint64_t) -> absl::StatusOr<Vertices> { return f.source.mesh.vertices; }}, {},
      [&](uint64_t i, Vertices) {
        if (i == 2) stopper = std::thread([&] { server->Shutdown(std::chrono::seconds(20)); });
        ++delivered;
        return absl::OkStatus();
      });
  stopper.join();
  EXPECT_TRUE(status.ok()) << status;
  EXPECT_EQ(delivered.load(), 20);
}

// SIGTERM's drain: health says NOT_SERVING at once, but new calls are accepted for the
// drain delay (a proxy needs a few seconds to notice and would send them here meanwhile);
// only then are they refused.
TEST(ServiceShutdownTest, NewCallsDuringTheDrainDelaySucceed) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  ClientOptions once;
  once.max_attempts = 1;  // no retry can hide a refusal
  auto client = Connect(*server, once);
  Fixture f;
  ASSERT_TRUE(client->EnsureMeshes({&f.source, &f.target}, f.target.id).ok());
  const auto signalled = std::chrono::steady_clock::now();
  std::thread drain(
      [&] { server->Shutdown(std::chrono::milliseconds(1500), std::chrono::seconds(5)); });
  auto health = [&] {
    absl::StatusOr<std::string> h = client->Health(std::chrono::seconds(5));
    return h.ok() ? *h : h.status().ToString();
  };
  for (int i = 0; i < 200 && health() != "NOT_SERVING"; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(health(), "NOT_SERVING");
  for (const int at_ms : {100, 1000}) {
    std::this_thread::sleep_until(signalled + std::chrono::milliseconds(at_ms));
    absl::StatusOr<Vertices> result = client->Transfer(f.source, f.source.mesh.vertices, f.target);
    EXPECT_TRUE(result.ok()) << at_ms << " ms into the drain: " << result.status();
  }
  std::this_thread::sleep_until(signalled + std::chrono::milliseconds(1700));
  absl::StatusOr<v1::ModelInfo> refused = client->ModelInfo();
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kUnavailable) << refused.status();
  drain.join();
}

TEST(ServiceShutdownTest, EndDrainDelayStartsRefusingAtOnce) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  const auto start = std::chrono::steady_clock::now();
  std::thread drain([&] { server->Shutdown(std::chrono::seconds(600), std::chrono::seconds(5)); });
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  server->EndDrainDelay();
  drain.join();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(60))
      << "the 600 s drain delay was not cut short";
}

// --max-connection-age closes connections for rebalancing, but a stream running on an aged
// connection finishes: with an age of 0.5 s (and --grace 0.5 s, which used to bound the
// age's grace too) a 3 s stream from a client without resume gets every frame and OK.
TEST(ServiceLongStreamTest, ConnectionAgeDoesNotCutARunningStream) {
  ServerOptions options = TestOptions();
  options.max_connection_age = std::chrono::milliseconds(500);
  options.grace = std::chrono::milliseconds(500);
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  Fixture f;
  ASSERT_TRUE(client->EnsureMeshes({&f.source, &f.target}, f.target.id).ok());
  auto stub = v1::Retarget::NewStub(  // no resume, no retry
      grpc::CreateChannel(server->address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  auto call = stub->StreamTransfer(&context);
  v1::StreamTransferRequest header;
  header.mutable_header()->set_source_mesh_id(f.source.id);
  header.mutable_header()->set_target_mesh_id(f.target.id);
  ASSERT_TRUE(call->Write(header));
  v1::StreamTransferResponse response;
  ASSERT_TRUE(call->Read(&response));
  const Vertices& v = f.source.mesh.vertices;
  int answered = 0;
  const int frames = 30;
  for (int i = 0; i < frames; ++i) {
    v1::StreamTransferRequest frame;
    frame.mutable_frame()->set_index(i);
    v1::EncodedPositions* p = frame.mutable_frame()->mutable_positions();
    p->set_encoding(v1::POSITION_ENCODING_RAW_FLOAT32);
    p->set_vertex_count(static_cast<uint32_t>(v.rows()));
    p->set_data(std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float)));
    if (!call->Write(frame) || !call->Read(&response)) break;
    ++answered;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  call->WritesDone();
  const grpc::Status status = call->Finish();
  EXPECT_EQ(answered, frames);
  EXPECT_TRUE(status.ok()) << status.error_code() << ": " << status.error_message();
}

// gRPC binds with SO_REUSEPORT unless told not to: a second server on a port in use would
// share it silently. It must fail to start instead, saying why.
TEST(ServiceStartTest, SecondServerOnAPortInUseFailsToStart) {
  auto first = StartServer();
  ASSERT_NE(first, nullptr);
  ServerOptions options = TestOptions();
  options.listen = first->address();
  absl::StatusOr<std::unique_ptr<RiglessServer>> second = RiglessServer::Start(options);
  ASSERT_FALSE(second.ok()) << "a second server started on " << first->address();
  EXPECT_NE(second.status().message().find("address already in use"), std::string::npos)
      << second.status();
  EXPECT_NE(second.status().message().find(first->address()), std::string::npos) << second.status();
  EXPECT_TRUE(Connect(*first)->ModelInfo().ok());
}

// The client's retry budget spans a replica that is away for a few seconds (a restart, a
// proxy that has not yet noticed a drain): with the default options a call made while
// nothing listens succeeds once a server is back 3 s later.
TEST(ClientRetryTest, DefaultRetriesSpanAFewSecondsWithoutAServer) {
  ServerOptions options = TestOptions();
  auto first = StartServer(options);
  ASSERT_NE(first, nullptr);
  options.listen = first->address();
  ClientOptions defaults;
  defaults.address = first->address();
  auto client = *Client::Create(defaults);
  Fixture f;
  ASSERT_TRUE(client->Transfer(f.source, f.source.mesh.vertices, f.target).ok());
  first->Shutdown(std::chrono::milliseconds(0));
  std::unique_ptr<RiglessServer> second;
  std::thread restart([&] {
    std::this_thread::sleep_for(std::chrono::seconds(3));
    second = StartServer(options);
  });
  absl::StatusOr<Vertices> result = client->Transfer(f.source, f.source.mesh.vertices, f.target);
  restart.join();
  EXPECT_TRUE(result.ok()) << result.status();
}

TEST(ServiceStartTest, CorruptModelFailsToStart) {
  const std::string path = ::testing::TempDir() + "/corrupt.safetensors";
  std::ofstream(path) << "not a safetensors file";
  ServerOptions options = TestOptions();
  options.model = path;
  absl::StatusOr<std::unique_ptr<RiglessServer>> server = RiglessServer::Start(options);
  ASSERT_FALSE(server.ok());
  EXPECT_NE(server.status().message().find(path), std::string::npos) << server.status();
}

}  // namespace
}  // namespace rigless::server

namespace rigless::server {
namespace {

// Holds every worker of a pool busy until Release (or destruction): a test's controllable
// stand-in for slow work, independent of how fast anything is computed.
class PoolGate {
 public:
  explicit PoolGate(WorkerPool& pool) {
    for (int i = 0; i < pool.threads(); ++i) {
      EXPECT_TRUE(pool.TrySubmit([this] {
        std::unique_lock<std::mutex> lock(mutex_);
        ++held_;
        changed_.notify_all();
        changed_.wait(lock, [this] { return released_; });
        --held_;  // the destructor waits for this: the gate outlives every held worker
        changed_.notify_all();
      }));
    }
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [&] { return held_ == pool.threads(); });
  }
  ~PoolGate() {
    Release();
    // A worker still inside its wait reads released_ after waking: destroying the gate
    // before every worker has left was a stack-use-after-scope (ASan, CI).
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [this] { return held_ == 0; });
  }
  void Release() {
    std::lock_guard<std::mutex> lock(mutex_);
    released_ = true;
    changed_.notify_all();
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  int held_ = 0;
  bool released_ = false;
};

// A prepare_hook whose preparations wait at `gate` until the test opens it, unless their
// control stops them first (the call's client gone, the deadline).
std::function<absl::Status(const std::string&, const PrepareControl&)> HoldAt(
    testing::PreparationGate& gate) {
  return [&gate](const std::string& id, const PrepareControl& control) {
    return gate.Hold(id, control);
  };
}

grpc::Status RawUpload(v1::Retarget::Stub& stub, const MeshRef& mesh,
                       std::chrono::milliseconds deadline = std::chrono::seconds(60)) {
  v1::UploadMeshResponse response;
  return RawUpload(stub, mesh.id, mesh.draco, mesh.name, &response, deadline);
}

std::unique_ptr<v1::Retarget::Stub> RawStub(const RiglessServer& server) {
  return v1::Retarget::NewStub(
      grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
}

// The frame workers are held busy by a gate (not by a slow preparation: preparing runs on
// its own threads, and a test about queue limits must not depend on how fast anything is).
TEST(ServiceQueueTest, FullQueueAnswersResourceExhausted) {
  ServerOptions options = TestOptions();
  options.threads = 1;
  options.queue_capacity = 0;
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  Fixture f;
  ASSERT_TRUE(client->EnsureMeshes({&f.source, &f.target}, f.target.id).ok());
  auto stub = RawStub(*server);
  v1::GetSkinningRequest request;
  request.set_mesh_id(f.target.id);
  grpc::Status s;
  {
    PoolGate busy(server->service().pool());
    grpc::ClientContext context;
    v1::GetSkinningResponse response;
    s = stub->GetSkinning(&context, request, &response);
    // Preparation does not wait for the frame workers: a new mesh is accepted meanwhile.
    const MeshRef other = *Client::EncodeMesh(testing::Jittered(f.source.mesh, 0.01f, 7), "other");
    EXPECT_TRUE(RawUpload(*stub, other).ok());
  }
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  v1::ErrorDetail detail;
  ASSERT_TRUE(wire::ErrorDetailOf(s, &detail));
  EXPECT_EQ(detail.reason(), "QUEUE_FULL");
  EXPECT_GT(detail.retry_after_ms(), 0u);
  // The client library backs off and retries: the same request through it succeeds.
  EXPECT_TRUE(client->Skinning(f.target).ok());
}

// One preparation held at a gate, a prepare queue of 0: a second new mesh is refused with a
// retry hint, while frames of meshes already prepared keep flowing; once the gate opens the
// client library's retry uploads it.
TEST(ServicePrepareTest, FullPrepareQueueAnswersResourceExhaustedWithARetryHint) {
  const MeshRef first = *Client::EncodeMesh(testing::StickFigure(3), "first");
  const MeshRef second =
      *Client::EncodeMesh(testing::Jittered(testing::StickFigure(3), 0.01f, 5), "second");
  testing::PreparationGate held(first.id);
  ServerOptions options = TestOptions();
  options.prepare.threads = 1;
  options.prepare.queue_capacity = 0;
  options.prepare_hook = HoldAt(held);
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);
  auto client = Connect(*server);
  Fixture f;
  ASSERT_TRUE(client->EnsureMeshes({&f.source, &f.target}, f.target.id).ok());
  auto stub = RawStub(*server);
  grpc::Status first_status;
  std::thread first_upload([&] { first_status = RawUpload(*stub, first); });
  held.WaitStarted(1);
  grpc::Status refused = RawUpload(*stub, second);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  v1::ErrorDetail detail;
  ASSERT_TRUE(wire::ErrorDetailOf(refused, &detail));
  EXPECT_EQ(detail.reason(), "QUEUE_FULL");
  EXPECT_GE(detail.retry_after_ms(), 100u);
  EXPECT_NE(refused.error_message().find("--prepare-queue 0"), std::string::npos)
      << refused.error_message();
  // Frames do not wait for preparations.
  EXPECT_TRUE(client->Transfer(f.source, f.source.mesh.vertices, f.target).ok());
  std::thread release([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    held.Open();
  });
  // The client library honours the hint and retries until the queue has room.
  EXPECT_TRUE(client->EnsureMeshes({&second}, second.id).ok());
  release.join();
  first_upload.join();
  EXPECT_TRUE(first_status.ok()) << first_status.error_message();
  const std::string metrics = Scrape(server->metrics_port());
  EXPECT_GE(MetricValue(metrics, "rigless_prepare_total{result=\"rejected\"}"), 1);
  EXPECT_EQ(MetricValue(metrics, "rigless_prepare_total{result=\"ok\"}"), 4);
}

// An upload whose client gives up while its mesh is being prepared: the preparation stops
// (it is not finished for nobody) and is counted as cancelled; nothing is cached.
TEST(ServicePrepareTest, PreparationStopsWhenItsCallerHasGone) {
  testing::PreparationGate gate;
  ServerOptions options = TestOptions();
  options.prepare_hook = HoldAt(gate);
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);
  auto stub = RawStub(*server);
  Fixture f;
  grpc::Status s = RawUpload(*stub, f.source, std::chrono::milliseconds(300));
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
  const absl::Status stopped = gate.WaitStopped(1).front();
  EXPECT_TRUE(absl::IsCancelled(stopped)) << stopped;
  std::string metrics;
  for (int i = 0; i < 200; ++i) {
    metrics = Scrape(server->metrics_port());
    if (MetricValue(metrics, "rigless_prepare_total{result=\"cancelled\"}") == 1) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(MetricValue(metrics, "rigless_prepare_total{result=\"cancelled\"}"), 1);
  EXPECT_EQ(MetricValue(metrics, "rigless_prepare_total{result=\"ok\"}"), 0);
  EXPECT_FALSE(server->cache().Contains(f.source.id));
}

// --prepare-timeout: a preparation that does not finish in time ends with DEADLINE_EXCEEDED
// (LIMIT_EXCEEDED naming the limit), and the replica keeps serving.
TEST(ServicePrepareTest, PreparationPastItsDeadlineIsRefused) {
  testing::PreparationGate gate;  // never released: only the deadline ends the preparation
  ServerOptions options = TestOptions();
  options.prepare.timeout = std::chrono::milliseconds(300);
  options.prepare_hook = HoldAt(gate);
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);
  auto stub = RawStub(*server);
  Fixture f;
  grpc::Status s = RawUpload(*stub, f.source);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
  v1::ErrorDetail detail;
  ASSERT_TRUE(wire::ErrorDetailOf(s, &detail));
  EXPECT_EQ(detail.reason(), "LIMIT_EXCEEDED");
  EXPECT_EQ(detail.limit(), 300u);
  EXPECT_NE(s.error_message().find("--prepare-timeout 0.3 s"), std::string::npos)
      << s.error_message();
}

// Concurrent uploads of one mesh, and a stream needing that mesh rebuilt, share one
// preparation.
TEST(ServicePrepareTest, ConcurrentUploadsOfOneMeshPrepareItOnce) {
  testing::PreparationGate gate;
  ServerOptions options = TestOptions();
  options.prepare_hook = HoldAt(gate);
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);
  Fixture f;
  std::vector<std::thread> uploads;
  std::vector<grpc::Status> results(3);
  for (int i = 0; i < 3; ++i) {
    uploads.emplace_back([&, i] { results[i] = RawUpload(*RawStub(*server), f.target); });
  }
  gate.WaitStarted(1);
  for (int i = 0; i < 500 && server->service().calls_in_flight() < 3; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_EQ(server->service().calls_in_flight(), 3);
  gate.Open();
  for (std::thread& t : uploads) t.join();
  for (const grpc::Status& r : results) EXPECT_TRUE(r.ok()) << r.error_message();
  EXPECT_EQ(server->cache().stats().builds, 1u);
}
// A replica lost mid-stream and replaced by a fresh one (empty cache) on the same address:
// the client resumes from the first unanswered frame, re-uploads on NOT_FOUND, and the
// callback sees every frame exactly once, in order.
TEST(ServiceResumeTest, ReplicaLostMidStreamLosesAndDuplicatesNoFrame) {
  ServerOptions options = TestOptions();
  auto first = StartServer(options);
  ASSERT_NE(first, nullptr);
  options.listen = first->address();
  ClientOptions client_options;
  client_options.max_attempts = 50;
  auto client = Connect(*first, client_options);
  Fixture f;
  std::unique_ptr<RiglessServer> second;
  std::vector<uint64_t> seen;
  std::thread replace;
  StreamStats stats;
  const int frames = 30;
  absl::Status status = client->Stream(
      f.source, f.target,
      {frames,
       [&](uint64_t i) -> absl::StatusOr<Vertices> {
         return testing::BendUpperHalf(f.source.mesh, 0.02f * i);
       }},
      {},
      [&](uint64_t i, Vertices) {
        seen.push_back(i);
        if (i == 9) {
          replace = std::thread([&] {
            first->Shutdown(std::chrono::milliseconds(0));  // cancels the stream
            second = StartServer(options);
          });
          replace.join();
        }
        return absl::OkStatus();
      },
      &stats);
  ASSERT_TRUE(status.ok()) << status;
  EXPECT_EQ(seen, FrameIndices(frames));  // every frame, once, in order
  EXPECT_GE(stats.resumes, 1u);
  EXPECT_EQ(stats.reuploads, 2u);  // the fresh replica had neither mesh
  ASSERT_NE(second, nullptr);
  EXPECT_EQ(second->cache().stats().builds, 2u);
}

// TLS and mTLS with certificates made by openssl for this test.
class ServiceTlsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = ::testing::TempDir() + "/rigless_tls_" + std::to_string(::getpid());
    const std::string d = dir_;
    const std::string script =
        "set -e; mkdir -p " + d + "; cd " + d +
        "; openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=rigless-test-ca"
        " -keyout ca.key -out ca.pem 2>/dev/null"
        "; for n in server client; do"
        " openssl req -newkey rsa:2048 -nodes -subj /CN=$n -keyout $n.key -out $n.csr 2>/dev/null;"
        " printf 'subjectAltName=DNS:localhost,IP:127.0.0.1' > $n.ext;"
        " openssl x509 -req -in $n.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 1"
        " -extfile $n.ext -out $n.pem 2>/dev/null; done";
    std::filesystem::create_directories(d);
    std::ofstream(d + "/make_certs.sh") << script;
    ok_ = std::system(("bash " + d + "/make_certs.sh").c_str()) == 0;
  }
  static std::string Read(const std::string& name) {
    std::ifstream in(dir_ + "/" + name);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  static inline std::string dir_;
  static inline bool ok_ = false;
};

TEST_F(ServiceTlsTest, TlsAndMutualTls) {
  ASSERT_TRUE(ok_) << "openssl could not make test certificates in " << dir_;
  ServerOptions options = TestOptions();
  options.tls_cert = dir_ + "/server.pem";
  options.tls_key = dir_ + "/server.key";
  options.tls_client_ca = dir_ + "/ca.pem";
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);

  ClientOptions mtls;
  mtls.tls = true;
  mtls.tls_root_ca = Read("ca.pem");
  mtls.tls_client_cert = Read("client.pem");
  mtls.tls_client_key = Read("client.key");
  mtls.max_attempts = 1;
  absl::StatusOr<v1::ModelInfo> info = Connect(*server, mtls)->ModelInfo();
  EXPECT_TRUE(info.ok()) << info.status();

  ClientOptions no_client_cert = mtls;
  no_client_cert.tls_client_cert.clear();
  no_client_cert.tls_client_key.clear();
  EXPECT_FALSE(Connect(*server, no_client_cert)->ModelInfo().ok());

  ClientOptions plaintext;
  plaintext.max_attempts = 1;
  EXPECT_FALSE(Connect(*server, plaintext)->ModelInfo().ok());
}

}  // namespace
}  // namespace rigless::server

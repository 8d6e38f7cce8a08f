// Single-thread timings of the network stages on one mesh, as JSON:
//   network_benchmark WEIGHTS MESH.obj [REPEATS]
// Medians of REPEATS runs (the build machines are shared: medians, not minima),
// and the encoder's GFLOP/s from its analytic FLOP count.
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "cli/cli.h"
#include "core/io/mesh_io.h"
#include "core/model/network.h"
#include "core/model/transfer.h"
#include "core/preprocess/normalize.h"

namespace {

double MedianSeconds(const std::function<void()>& fn, int repeats) {
  fn();
  std::vector<double> times;
  for (int r = 0; r < repeats; ++r) {
    const auto start = std::chrono::steady_clock::now();
    fn();
    times.push_back(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  std::sort(times.begin(), times.end());
  return times[times.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  std::string weights, mesh_path;
  int repeats = 7;
  CLI::App app("Median time of each network stage on one mesh, single thread.",
               "network_benchmark");
  app.add_option("WEIGHTS", weights, "the model (safetensors)")->required();
  app.add_option("MESH", mesh_path, "the mesh (OBJ, PLY, OFF, STL)")->required();
  app.add_option("REPEATS", repeats, "timed runs per stage")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  if (std::optional<int> exit = rigless::cli::Parse(app, argc, argv)) return *exit;
  Eigen::setNbThreads(1);
  auto net = rigless::PoseTransferNetwork::Load(weights);
  auto mesh = rigless::ReadMesh(mesh_path);
  if (!net.ok() || !mesh.ok()) {
    std::fprintf(stderr, "%s\n", (!net.ok() ? net.status() : mesh.status()).ToString().c_str());
    return 1;
  }
  auto norm = rigless::ComputeNormalization(mesh->vertices);
  auto input = rigless::MakeNetworkMesh(rigless::Normalize(mesh->vertices, *norm), mesh->faces);
  if (!norm.ok() || !input.ok()) return 1;
  rigless::Workspace ws;
  const rigless::DenseWeights w = *net->PredictSkinning(input->features, input->graph, &ws);
  const rigless::DenseWeights h = net->PartPoolingWeights(w);
  const int k = net->num_parts();
  const rigless::PartCodes z = rigless::PartCodes::Random(k, net->config().part_code_width);
  rigless::PartTransformVectors t = rigless::PartTransformVectors::Zero(k, 7);
  t.col(3).setOnes();
  const double predictor = MedianSeconds(
      [&] { (void)net->PredictSkinning(input->features, input->graph, &ws); }, repeats);
  const double encoder =
      MedianSeconds([&] { (void)net->Encode(input->features, input->graph, h, &ws); }, repeats);
  const double decoder = MedianSeconds([&] { (void)net->Decode(z, z, t); }, repeats);
  const double flops =
      rigless::EncoderFlops(net->config(), input->vertices.rows(), input->graph.num_edges());
  // The roofline reference: a plain Eigen GEMM of the dominant shape (one block
  // of edge messages times the last GCU's lin1).
  const int width = net->config().trunk_widths.back();
  const rigless::RowMatrixXf a = rigless::RowMatrixXf::Random(rigless::kEdgeBlockRows, width);
  const rigless::RowMatrixXf b = rigless::RowMatrixXf::Random(width, width);
  rigless::RowMatrixXf c(a.rows(), width);
  const double gemm = MedianSeconds([&] { c.noalias() = a * b; }, 51);
  const double gemm_gflops = 2.0 * a.rows() * width * width * 1e-9 / gemm;
  std::printf(
      "{\"vertices\": %d, \"edges\": %d, \"predictor_s\": %.6f, \"encoder_s\": %.6f, "
      "\"decoder_s\": %.6f, \"encoder_gflop\": %.3f, \"encoder_gflops\": %.2f, "
      "\"gemm_gflops\": %.2f, \"roofline_ratio\": %.2f, \"workspace_mib\": %.1f}\n",
      static_cast<int>(input->vertices.rows()), input->graph.num_edges(), predictor, encoder,
      decoder, flops * 1e-9, flops * 1e-9 / encoder, gemm_gflops,
      flops * 1e-9 / encoder / gemm_gflops, ws.bytes() / 1048576.0);
  return 0;
}

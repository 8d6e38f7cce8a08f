// Measures what docs/draco.md and docs/proxy.md report.
//
//   rigless-measure-draco draco MESH...   size, ratio to raw float32, encode and
//                                         decode times, max error / height, for
//                                         several quantisation settings and both
//                                         Draco methods, totalled over MESH...
//   rigless-measure-draco proxy FACES MESH...
//                                         BuildProxy + ProxyToOriginal times
//
// MESH is anything ReadMesh reads, or a skinned character file (its rest mesh,
// loaded by core/io/character.h) for characters that have no OBJ.

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "cli/cli.h"
#include "core/codec/draco_codec.h"
#include "core/io/character.h"
#include "core/io/mesh_io.h"
#include "core/preprocess/proxy.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// A plain mesh file through ReadMesh; anything else (glTF, FBX, X, ...) as a
// skinned character's rest mesh through the core loader.
absl::StatusOr<rigless::Mesh> Load(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  if (ext == ".obj" || ext == ".ply" || ext == ".off" || ext == ".stl")
    return rigless::ReadMesh(path);
  absl::StatusOr<rigless::Character> character = rigless::LoadCharacter(path);
  if (!character.ok()) return character.status();
  return std::move(character->rest);
}

std::vector<rigless::Mesh> LoadAll(const std::vector<std::string>& paths) {
  std::vector<rigless::Mesh> meshes;
  for (const std::string& path : paths) {
    absl::StatusOr<rigless::Mesh> mesh = Load(path);
    if (!mesh.ok()) {
      std::fprintf(stderr, "%s\n", mesh.status().ToString().c_str());
      std::exit(1);
    }
    meshes.push_back(*std::move(mesh));
  }
  return meshes;
}

// Median of `repeats` timings of fn().
template <typename Fn>
double MedianSeconds(int repeats, Fn fn) {
  std::vector<double> t;
  for (int r = 0; r < repeats; ++r) {
    const auto a = Clock::now();
    fn();
    t.push_back(Seconds(a, Clock::now()));
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

int Draco(const std::vector<rigless::Mesh>& meshes) {
  struct Setting {
    const char* name;
    rigless::DracoOptions options;
  };
  const rigless::DracoMethod seq = rigless::DracoMethod::kSequential;
  const rigless::DracoMethod eb = rigless::DracoMethod::kEdgebreaker;
  const std::vector<Setting> settings = {
      {"sequential, 11 bits", {11, 7, seq}},          {"sequential, 14 bits", {14, 7, seq}},
      {"sequential, 16 bits", {16, 7, seq}},          {"sequential, lossless", {0, 7, seq}},
      {"sequential, 14 bits, level 0", {14, 0, seq}}, {"edgebreaker, 11 bits", {11, 7, eb}},
      {"edgebreaker, 14 bits", {14, 7, eb}},          {"edgebreaker, 16 bits", {16, 7, eb}},
      {"edgebreaker, lossless", {0, 7, eb}},
  };
  double raw_total = 0;
  int vertices = 0, faces = 0;
  for (const rigless::Mesh& m : meshes) {
    raw_total += 12.0 * m.num_vertices() + 12.0 * m.num_faces();
    vertices += m.num_vertices();
    faces += m.num_faces();
  }
  std::printf("%zu meshes, %d vertices, %d faces, raw float32 %.0f bytes\n\n", meshes.size(),
              vertices, faces, raw_total);
  std::printf(
      "| setting | bytes | ratio | min..max ratio | encode ms/mesh | decode ms/mesh | "
      "max error / height | same order |\n|---|---:|---:|---|---:|---:|---:|---|\n");
  for (const Setting& s : settings) {
    double bytes_total = 0, encode = 0, decode = 0, worst = 0;
    double min_ratio = 1e30, max_ratio = 0;
    bool same_order = true;
    for (const rigless::Mesh& m : meshes) {
      absl::StatusOr<std::string> bytes = rigless::EncodeDraco(m, s.options);
      if (!bytes.ok()) {
        std::fprintf(stderr, "%s: %s\n", s.name, bytes.status().ToString().c_str());
        return 1;
      }
      absl::StatusOr<rigless::Mesh> back = rigless::DecodeDraco(*bytes);
      if (!back.ok()) {
        std::fprintf(stderr, "%s: %s\n", s.name, back.status().ToString().c_str());
        return 1;
      }
      encode += MedianSeconds(5, [&] { (void)rigless::EncodeDraco(m, s.options); });
      decode += MedianSeconds(5, [&] { (void)rigless::DecodeDraco(*bytes); });
      const double raw = 12.0 * m.num_vertices() + 12.0 * m.num_faces();
      bytes_total += bytes->size();
      min_ratio = std::min(min_ratio, raw / bytes->size());
      max_ratio = std::max(max_ratio, raw / bytes->size());
      const double height = m.vertices.col(1).maxCoeff() - m.vertices.col(1).minCoeff();
      if (back->num_vertices() == m.num_vertices() && back->faces == m.faces) {
        worst = std::max(worst, (back->vertices - m.vertices).rowwise().norm().maxCoeff() / height);
      } else {
        same_order = false;
      }
    }
    const double n = static_cast<double>(meshes.size());
    std::printf("| %s | %.0f | %.2f | %.2f..%.2f | %.3f | %.3f | %s | %s |\n", s.name, bytes_total,
                raw_total / bytes_total, min_ratio, max_ratio, 1e3 * encode / n, 1e3 * decode / n,
                same_order ? std::to_string(worst).c_str() : "n/a", same_order ? "yes" : "no");
  }
  return 0;
}

int Proxy(int max_faces, const std::vector<rigless::Mesh>& meshes,
          const std::vector<std::string>& names) {
  std::printf(
      "| mesh | vertices | faces | proxy faces | components | refused | BuildProxy ms | "
      "Transfer (40 ch) ms |\n|---|---:|---:|---:|---:|---:|---:|---:|\n");
  for (size_t i = 0; i < meshes.size(); ++i) {
    const rigless::Mesh& m = meshes[i];
    absl::StatusOr<rigless::Proxy> proxy;
    const double build =
        MedianSeconds(3, [&] { proxy = rigless::BuildProxy(m, {.max_faces = max_faces}); });
    if (!proxy.ok()) {
      std::fprintf(stderr, "%s: %s\n", names[i].c_str(), proxy.status().ToString().c_str());
      return 1;
    }
    const Eigen::MatrixXf w = Eigen::MatrixXf::Constant(proxy->mesh.num_vertices(), 40, 1.0f / 40);
    const double transfer = MedianSeconds(5, [&] { (void)rigless::ProxyToOriginal(*proxy, w); });
    std::printf("| %s | %d | %d | %d | %d | %d | %.1f | %.2f |\n",
                std::filesystem::path(names[i]).filename().c_str(), m.num_vertices(), m.num_faces(),
                proxy->mesh.num_faces(), proxy->num_components, proxy->refused_faces, 1e3 * build,
                1e3 * transfer);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("Measures what docs/draco.md and docs/proxy.md report.", "rigless-measure-draco");
  app.require_subcommand(1);
  std::vector<std::string> paths;
  int faces = 0;
  CLI::App* draco = app.add_subcommand(
      "draco",
      "size, ratio to raw float32, encode and decode times, max error / height, for several "
      "quantisation settings and both Draco methods, totalled over MESH...");
  draco->add_option("MESH", paths, "meshes (ReadMesh) or skinned characters (their rest mesh)")
      ->required();
  CLI::App* proxy = app.add_subcommand("proxy", "BuildProxy + ProxyToOriginal times");
  proxy->add_option("FACES", faces, "the proxy's face budget")
      ->required()
      ->check(CLI::PositiveNumber);
  proxy->add_option("MESH", paths, "meshes (ReadMesh) or skinned characters (their rest mesh)")
      ->required();
  if (std::optional<int> exit = rigless::cli::Parse(app, argc, argv)) return *exit;
  if (draco->parsed()) return Draco(LoadAll(paths));
  return Proxy(faces, LoadAll(paths), paths);
}

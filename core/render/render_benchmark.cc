// Rasteriser timing: a UV sphere of about 100k triangles into a 512x512 tile.
//   build/core/render/render_benchmark --benchmark_format=json
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>

#include "core/render/contact_sheet.h"
#include "core/render/rasterizer.h"

namespace rigless::render {
namespace {

// Sphere with `rings` latitude bands and `segments` longitudes: 2 * segments * (rings - 1)
// triangles.
Mesh UvSphere(int rings, int segments) {
  Mesh m;
  m.vertices.resize((rings + 1) * segments, 3);
  for (int r = 0; r <= rings; ++r) {
    const float theta = std::numbers::pi_v<float> * r / rings;
    for (int s = 0; s < segments; ++s) {
      const float phi = 2 * std::numbers::pi_v<float> * s / segments;
      m.vertices.row(r * segments + s) << std::sin(theta) * std::cos(phi), std::cos(theta),
          std::sin(theta) * std::sin(phi);
    }
  }
  m.faces.resize(2 * rings * segments, 3);
  int f = 0;
  for (int r = 0; r < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      const int a = r * segments + s, b = r * segments + (s + 1) % segments;
      const int c = a + segments, d = b + segments;
      m.faces.row(f++) << a, c, b;
      m.faces.row(f++) << b, c, d;
    }
  }
  return m;
}

void BM_RenderMesh(benchmark::State& state) {
  const int side = static_cast<int>(state.range(1));
  const Mesh mesh =
      UvSphere(static_cast<int>(state.range(0)), 2 * static_cast<int>(state.range(0)));
  Image image(side, side);
  const ViewBounds bounds = ProjectedBounds(mesh.vertices, View::kFront);
  const OrthoCamera camera =
      CenteredCamera(bounds, View::kFront, FitScale(bounds, side, side, 0.05f));
  for (auto _ : state) {
    benchmark::DoNotOptimize(RenderMesh(mesh, {}, camera, {}, {0, 0, side, side}, image));
  }
  state.counters["triangles"] = mesh.num_faces();
  state.counters["pixels"] = side * side;
}
// 158 rings x 316 segments = 99,856 triangles; 50 rings = 10k.
BENCHMARK(BM_RenderMesh)
    ->Args({158, 512})
    ->Args({50, 512})
    ->Args({158, 2048})
    ->Unit(benchmark::kMillisecond);

void BM_ContactSheet(benchmark::State& state) {
  const Mesh mesh = UvSphere(158, 316);
  std::vector<std::vector<SheetTile>> rows(2);
  for (View v : {View::kFront, View::kSide}) {
    for (int c = 0; c < 4; ++c) rows[v == View::kSide].push_back({&mesh, {}, v, "tile"});
  }
  ContactSheetOptions options;
  for (auto _ : state) benchmark::DoNotOptimize(RenderContactSheet(rows, options));
  state.counters["tiles"] = 8;
}
BENCHMARK(BM_ContactSheet)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace rigless::render

BENCHMARK_MAIN();

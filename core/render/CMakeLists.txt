# Rendering for people: a CPU rasteriser, PNG output and contact sheets (docs/rendering.md).
target_sources(rigless_core PRIVATE
  contact_sheet.cc
  image.cc
  palette.cc
  rasterizer.cc)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(image_test SOURCES image_test.cc LIBS rigless_core rigless_stb)
  rigless_add_test(rasterizer_test SOURCES rasterizer_test.cc LIBS rigless_core)
  rigless_add_test(palette_test SOURCES palette_test.cc LIBS rigless_core)
  rigless_add_test(contact_sheet_test SOURCES contact_sheet_test.cc LIBS rigless_core)
endif()

# Timing of the rasteriser (docs/rendering.md quotes it); built when Google Benchmark is found.
find_package(benchmark CONFIG QUIET)
if(benchmark_FOUND)
  add_executable(render_benchmark render_benchmark.cc)
  target_link_libraries(render_benchmark PRIVATE rigless_core benchmark::benchmark)
  rigless_target_warnings(render_benchmark)
endif()

# rigless_render: rendering for people: a CPU rasteriser, PNG output and contact sheets
# (docs/rendering.md).
add_library(rigless_render STATIC contact_sheet.cc image.cc palette.cc rasterizer.cc)
target_link_libraries(rigless_render PUBLIC rigless_geometry PRIVATE rigless_stb)
rigless_target_warnings(rigless_render)

rigless_add_test(image_test SOURCES image_test.cc LIBS rigless_render rigless_stb)
rigless_add_test(rasterizer_test SOURCES rasterizer_test.cc LIBS rigless_render)
rigless_add_test(palette_test SOURCES palette_test.cc LIBS rigless_render)
rigless_add_test(contact_sheet_test SOURCES contact_sheet_test.cc LIBS rigless_render)

# Timing of the rasteriser (docs/rendering.md quotes it); built when Google Benchmark is found.
find_package(benchmark CONFIG QUIET)
if(benchmark_FOUND)
  add_executable(render_benchmark render_benchmark.cc)
  target_link_libraries(render_benchmark PRIVATE rigless_render benchmark::benchmark)
  rigless_target_warnings(render_benchmark)
endif()

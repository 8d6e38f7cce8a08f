# rigless_metrics: a small Prometheus client (registry, text exposition format 0.0.4, and an
# HTTP endpoint for scrapes). prometheus-cpp is not packaged in Debian 12; this is the subset
# the server needs, with only the standard library, POSIX sockets and abseil.
add_library(rigless_metrics STATIC registry.cc http_exposer.cc)
target_include_directories(rigless_metrics PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(rigless_metrics
  PUBLIC absl::status absl::statusor absl::strings absl::str_format Threads::Threads)
rigless_target_warnings(rigless_metrics)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(metrics_registry_test SOURCES registry_test.cc LIBS rigless_metrics)
  # GCC 12 at -O3 raises a false -Wrestrict inside std::string (GCC bug 105329); clang has
  # no such warning (and rejects the unknown option under -Werror).
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(metrics_registry_test PRIVATE -Wno-restrict)
  endif()
  rigless_add_test(metrics_exposer_test SOURCES http_exposer_test.cc LIBS rigless_metrics)
endif()

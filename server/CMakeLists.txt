# rigless_server: the gRPC service over the core/ libraries (docs/architecture.md), and the
# rigless-server binary. Metrics: prometheus-cpp (Debian's prometheus-cpp-dev), its pull
# exposer serving GET /metrics on the metrics port.

add_library(rigless_server STATIC
  call_watchdog.cc errors.cc flags.cc log.cc mesh_cache.cc prepare_queue.cc run.cc server.cc
  service.cc service_metrics.cc worker_pool.cc)
target_link_libraries(rigless_server
  PUBLIC rigless_retarget rigless_codec rigless_simd rigless_proto rigless_wire gRPC::grpc++ prometheus-cpp::core
  PRIVATE gRPC::grpc++_reflection OpenSSL::Crypto prometheus-cpp::pull)
# flags.h declares the server's flags on a CLI::App (cli/cli.h).
target_link_libraries(rigless_server PUBLIC rigless_cli)
rigless_target_warnings(rigless_server)

add_executable(rigless-server main.cc)
target_link_libraries(rigless-server PRIVATE rigless_server)
rigless_target_warnings(rigless-server)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(mesh_cache_test SOURCES mesh_cache_test.cc LIBS rigless_server)
  rigless_add_test(worker_pool_test SOURCES worker_pool_test.cc LIBS rigless_server)
  rigless_add_test(prepare_queue_test SOURCES prepare_queue_test.cc LIBS rigless_server)
  rigless_add_test(flags_test SOURCES flags_test.cc LIBS rigless_server)
  rigless_add_test(call_watchdog_test SOURCES call_watchdog_test.cc LIBS rigless_server)
  rigless_add_test(service_test SOURCES service_test.cc LIBS rigless_server rigless_client)
endif()

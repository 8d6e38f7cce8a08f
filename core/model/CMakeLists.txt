# Network inference (Eigen, float32): weights file, folded layers, predictor/encoder/decoder.
target_sources(rigless_core PRIVATE
  model_config.cc
  tensor_names.cc
  safetensors.cc
  weights.cc
  layers.cc
  network.cc
  transfer.cc)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(weights_test SOURCES weights_test.cc LIBS rigless_core nlohmann_json::nlohmann_json)
  rigless_add_test(tensor_names_test SOURCES tensor_names_test.cc
                   LIBS rigless_core nlohmann_json::nlohmann_json)
  rigless_add_test(network_test SOURCES network_test.cc LIBS rigless_core)
  add_executable(network_benchmark network_benchmark.cc)
  target_link_libraries(network_benchmark PRIVATE rigless_core)
  rigless_target_warnings(network_benchmark)
endif()

# rigless_model: network inference (Eigen, float32; docs/network.md): the weights file,
# folded layers, predictor / encoder / decoder, and the per-frame transfer through them.
add_library(rigless_model STATIC model_config.cc tensor_names.cc safetensors.cc weights.cc
  layers.cc network.cc transfer.cc)
target_link_libraries(rigless_model PUBLIC rigless_preprocess rigless_skinning rigless_simd
  PRIVATE nlohmann_json::nlohmann_json)
rigless_target_warnings(rigless_model)

rigless_add_test(weights_test SOURCES weights_test.cc LIBS rigless_model nlohmann_json::nlohmann_json)
rigless_add_test(tensor_names_test SOURCES tensor_names_test.cc
                 LIBS rigless_model nlohmann_json::nlohmann_json)
rigless_add_test(network_test SOURCES network_test.cc LIBS rigless_model rigless_io)
if(RIGLESS_BUILD_TESTS)
  add_executable(network_benchmark network_benchmark.cc)
  target_link_libraries(network_benchmark PRIVATE rigless_model rigless_io rigless_cli)
  rigless_target_warnings(network_benchmark)
endif()

# Evaluation: manifests of pose-transfer cases, predictors under test, the runners.
target_sources(rigless_core PRIVATE manifest.cc predictor.cc model_predictor.cc runner.cc
  part_transfer.cc parts_library.cc part_predictors.cc sequence.cc report_json.cc)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(manifest_test SOURCES manifest_test.cc LIBS rigless_core)
  rigless_add_test(runner_test SOURCES runner_test.cc LIBS rigless_core)
  rigless_add_test(part_transfer_test SOURCES part_transfer_test.cc LIBS rigless_core)
  rigless_add_test(parts_library_test SOURCES parts_library_test.cc LIBS rigless_core)
  rigless_add_test(part_predictors_test SOURCES part_predictors_test.cc LIBS rigless_core)
  rigless_add_test(sequence_test SOURCES sequence_test.cc LIBS rigless_core)
endif()

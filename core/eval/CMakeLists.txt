# Evaluation: manifests of pose-transfer cases, predictors under test, the runner.
target_sources(rigless_core PRIVATE manifest.cc predictor.cc model_predictor.cc runner.cc)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(manifest_test SOURCES manifest_test.cc LIBS rigless_core)
  rigless_add_test(runner_test SOURCES runner_test.cc LIBS rigless_core)
endif()

# rigless_eval: evaluation (docs/evaluation.md): manifests of pose-transfer cases, the
# predictors under test and the baselines, the runners and their JSON reports.
add_library(rigless_eval STATIC manifest.cc predictor.cc model_predictor.cc runner.cc
  rigid_part_motion.cc parts_library.cc part_predictors.cc sequence.cc report_json.cc)
target_link_libraries(rigless_eval PUBLIC rigless_retarget rigless_quality rigless_io
  PRIVATE nlohmann_json::nlohmann_json)
rigless_target_warnings(rigless_eval)

rigless_add_test(manifest_test SOURCES manifest_test.cc LIBS rigless_eval)
rigless_add_test(runner_test SOURCES runner_test.cc LIBS rigless_eval)
rigless_add_test(rigid_part_motion_test SOURCES rigid_part_motion_test.cc LIBS rigless_eval)
rigless_add_test(parts_library_test SOURCES parts_library_test.cc LIBS rigless_eval)
rigless_add_test(part_predictors_test SOURCES part_predictors_test.cc LIBS rigless_eval)
rigless_add_test(sequence_test SOURCES sequence_test.cc LIBS rigless_eval)

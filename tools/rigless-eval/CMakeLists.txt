add_executable(rigless-eval main.cc)
target_link_libraries(rigless-eval PRIVATE rigless_eval rigless_cli)
rigless_target_warnings(rigless-eval)

if(RIGLESS_BUILD_TESTS)
  # The command line contract: --help lists the baselines and succeeds; bad arguments fail.
  add_test(NAME rigless_eval_help COMMAND rigless-eval --help)
  set_tests_properties(rigless_eval_help PROPERTIES PASS_REGULAR_EXPRESSION
                       "identity: .*oracle: .*nn-parts: .*self-fit: .*--temporal-filter")
  add_test(NAME rigless_eval_rejects_bad_limit
           COMMAND rigless-eval --manifest m.jsonl --baseline identity --limit x)
  add_test(NAME rigless_eval_rejects_two_predictors
           COMMAND rigless-eval --manifest m.jsonl --baseline identity --predictions d)
  add_test(NAME rigless_eval_rejects_unknown_baseline
           COMMAND rigless-eval --manifest m.jsonl --baseline magic)
  add_test(NAME rigless_eval_rejects_manifest_and_sequences
           COMMAND rigless-eval --manifest m.jsonl --sequences s.jsonl --baseline identity)
  set_tests_properties(rigless_eval_rejects_bad_limit rigless_eval_rejects_two_predictors
                       rigless_eval_rejects_unknown_baseline
                       rigless_eval_rejects_manifest_and_sequences PROPERTIES WILL_FAIL TRUE)
  # Options a predictor does not take are named by their flag, before any file is read.
  add_test(NAME rigless_eval_rejects_smooth_for_identity
           COMMAND rigless-eval --manifest m.jsonl --baseline identity --smooth 3)
  set_tests_properties(rigless_eval_rejects_smooth_for_identity PROPERTIES
                       PASS_REGULAR_EXPRESSION "--baseline identity does not take --smooth")
  add_test(NAME rigless_eval_nn_parts_needs_library
           COMMAND rigless-eval --manifest m.jsonl --baseline nn-parts)
  set_tests_properties(rigless_eval_nn_parts_needs_library PROPERTIES
                       PASS_REGULAR_EXPRESSION "--baseline nn-parts needs --library")
  add_test(NAME rigless_eval_temporal_filter_needs_sequences
           COMMAND rigless-eval --manifest m.jsonl --baseline oracle --temporal-filter 0.5)
  set_tests_properties(rigless_eval_temporal_filter_needs_sequences PROPERTIES
                       PASS_REGULAR_EXPRESSION "--temporal-filter needs --sequences")
endif()

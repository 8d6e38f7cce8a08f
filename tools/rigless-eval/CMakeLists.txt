add_executable(rigless-eval main.cc)
target_link_libraries(rigless-eval PRIVATE rigless_core)
rigless_target_warnings(rigless-eval)

if(RIGLESS_BUILD_TESTS)
  # The command line contract: --help lists the baselines and succeeds; bad arguments fail.
  add_test(NAME rigless_eval_help COMMAND rigless-eval --help)
  set_tests_properties(rigless_eval_help PROPERTIES PASS_REGULAR_EXPRESSION "identity: ")
  add_test(NAME rigless_eval_rejects_bad_limit
           COMMAND rigless-eval --manifest m.jsonl --baseline identity --limit x)
  add_test(NAME rigless_eval_rejects_two_predictors
           COMMAND rigless-eval --manifest m.jsonl --baseline identity --predictions d)
  add_test(NAME rigless_eval_rejects_unknown_baseline
           COMMAND rigless-eval --manifest m.jsonl --baseline magic)
  set_tests_properties(rigless_eval_rejects_bad_limit rigless_eval_rejects_two_predictors
                       rigless_eval_rejects_unknown_baseline PROPERTIES WILL_FAIL TRUE)
endif()

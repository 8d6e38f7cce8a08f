# Pose-transfer metrics (docs/EVALUATION.md): MVE, PMD, edge error, part consistency.
target_sources(rigless_core PRIVATE pose_metrics.cc part_consistency.cc)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(pose_metrics_test SOURCES pose_metrics_test.cc LIBS rigless_core)
  rigless_add_test(part_consistency_test SOURCES part_consistency_test.cc LIBS rigless_core)
endif()

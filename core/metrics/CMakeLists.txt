# Pose-transfer metrics (docs/EVALUATION.md): MVE, PMD, edge error, part consistency,
# and the temporal ones of clip sequences (acceleration error, jitter ratio).
target_sources(rigless_core PRIVATE pose_metrics.cc part_consistency.cc temporal_metrics.cc)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(pose_metrics_test SOURCES pose_metrics_test.cc LIBS rigless_core)
  rigless_add_test(part_consistency_test SOURCES part_consistency_test.cc LIBS rigless_core)
  rigless_add_test(temporal_metrics_test SOURCES temporal_metrics_test.cc LIBS rigless_core)
endif()

# rigless_quality: how close a transferred pose is to the truth (docs/evaluation.md): MVE,
# PMD, edge error, part consistency, and the temporal measures of clip sequences
# (acceleration error, jitter ratio).
add_library(rigless_quality STATIC pose_metrics.cc part_consistency.cc temporal_metrics.cc)
target_link_libraries(rigless_quality PUBLIC rigless_geometry)
rigless_target_warnings(rigless_quality)

rigless_add_test(pose_metrics_test SOURCES pose_metrics_test.cc LIBS rigless_quality)
rigless_add_test(part_consistency_test SOURCES part_consistency_test.cc LIBS rigless_quality)
rigless_add_test(temporal_metrics_test SOURCES temporal_metrics_test.cc LIBS rigless_quality)

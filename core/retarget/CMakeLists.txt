target_sources(rigless_core PRIVATE refine.cc retargeter.cc temporal_filter.cc)
rigless_add_test(retargeter_test SOURCES retargeter_test.cc LIBS rigless_core)
rigless_add_test(refine_test SOURCES refine_test.cc LIBS rigless_core)
rigless_add_test(temporal_filter_test SOURCES temporal_filter_test.cc LIBS rigless_core)

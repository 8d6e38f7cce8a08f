target_sources(rigless_core PRIVATE retargeter.cc)
rigless_add_test(retargeter_test SOURCES retargeter_test.cc LIBS rigless_core)

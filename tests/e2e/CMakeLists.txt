# End-to-end tests on real assets that span modules.
rigless_add_test(temporal_filter_clip_test SOURCES temporal_filter_clip_test.cc LIBS rigless_retarget rigless_io)

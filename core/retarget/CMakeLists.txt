# rigless_retarget: the Retargeter entry point (prepare a mesh once, transfer poses
# between prepared meshes), refinement, the temporal filter of part transforms and the
# attachment of loose pieces to the body surface.
add_library(rigless_retarget STATIC attached_pieces.cc refine.cc retargeter.cc temporal_filter.cc)
target_link_libraries(rigless_retarget PUBLIC rigless_model)
rigless_target_warnings(rigless_retarget)

rigless_add_test(retargeter_test SOURCES retargeter_test.cc LIBS rigless_retarget)
rigless_add_test(refine_test SOURCES refine_test.cc LIBS rigless_retarget)
rigless_add_test(temporal_filter_test SOURCES temporal_filter_test.cc LIBS rigless_retarget)
rigless_add_test(attached_pieces_test SOURCES attached_pieces_test.cc LIBS rigless_retarget rigless_testing)

# rigless_skinning: rotations, part centres, LBS (reference and top-k, on the simd
# kernels), per-part rigid fit, LBS fit of part transforms.
add_library(rigless_skinning STATIC rotation.cc articulation.cc rigid_fit.cc lbs_fit.cc)
target_link_libraries(rigless_skinning PUBLIC rigless_geometry PRIVATE rigless_simd)
rigless_target_warnings(rigless_skinning)

rigless_add_test(rotation_test SOURCES rotation_test.cc LIBS rigless_skinning)
rigless_add_test(articulation_test SOURCES articulation_test.cc LIBS rigless_skinning rigless_simd)
rigless_add_test(rigid_fit_test SOURCES rigid_fit_test.cc LIBS rigless_skinning)
rigless_add_test(lbs_fit_test SOURCES lbs_fit_test.cc LIBS rigless_skinning)

# Articulation model: rotations, part centres, LBS (reference and top-k), per-part rigid fit.
target_sources(rigless_core PRIVATE
  rotation.cc
  articulation.cc
  rigid_fit.cc
  lbs_fit.cc)

if(RIGLESS_BUILD_TESTS)
  rigless_add_test(rotation_test SOURCES rotation_test.cc LIBS rigless_core)
  rigless_add_test(articulation_test SOURCES articulation_test.cc LIBS rigless_core)
  rigless_add_test(rigid_fit_test SOURCES rigid_fit_test.cc LIBS rigless_core)
  rigless_add_test(lbs_fit_test SOURCES lbs_fit_test.cc LIBS rigless_core)
endif()

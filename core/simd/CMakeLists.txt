# rigless_simd: the arithmetic of the network's layers and of LBS, compiled once per
# instruction set and chosen at run time (simd_kernels.h). It sits below both model/ and
# skinning/, which share it. Three copies: the baseline with the project's flags, and on
# x86-64 an AVX2+FMA and an AVX-512 one, each with Eigen's namespace renamed so that the
# copies cannot be mixed.
add_library(rigless_simd STATIC simd_kernels.cc)
target_link_libraries(rigless_simd PUBLIC rigless_base)
rigless_target_warnings(rigless_simd)

function(rigless_simd_kernels isa)
  set(target rigless_simd_${isa})
  add_library(${target} OBJECT simd_kernels_impl.cc)
  target_link_libraries(${target} PRIVATE Eigen3::Eigen)
  target_include_directories(${target} PRIVATE ${CMAKE_SOURCE_DIR})
  target_compile_definitions(${target} PRIVATE RIGLESS_SIMD_NS=${isa})
  if(NOT isa STREQUAL "baseline")
    target_compile_definitions(${target} PRIVATE RIGLESS_SIMD_EIGEN_NS=rigless_eigen_${isa})
  endif()
  target_compile_options(${target} PRIVATE ${ARGN})
  rigless_target_warnings(${target})
  target_sources(rigless_simd PRIVATE $<TARGET_OBJECTS:${target}>)
endfunction()
rigless_simd_kernels(baseline)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  rigless_simd_kernels(avx2 -mavx2 -mfma)
  # GCC 12's own avx512fintrin.h trips its -Wmaybe-uninitialized (the `__Y` of the
  # undefined-vector helpers); not our code.
  rigless_simd_kernels(avx512 -mavx2 -mfma -mavx512f -mavx512dq -mavx512bw -mavx512vl
                       $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
  target_compile_definitions(rigless_simd PRIVATE RIGLESS_SIMD_HAVE_AVX2 RIGLESS_SIMD_HAVE_AVX512)
  if(RIGLESS_BUILD_TESTS)
    set(simd_allowed "rigless_eigen_avx2|rigless_eigen_avx512|rigless::simd::avx2::|rigless::simd::avx512::|DW.ref.__gxx_personality_v0")
    if(RIGLESS_SANITIZE OR RIGLESS_FUZZ)
      # Only the sanitizer build (clang 14, the asan preset) emits these into the copies:
      # UBSan's -fsanitize=function adds weak typeinfo objects of function types (data, the
      # same bytes in every copy), and with ASan + coverage instrumentation the inline
      # std::bad_alloc() of Eigen's throw_std_bad_alloc stays out of line, as scalar code (a
      # shadow check and the vtable store; no vector instructions). The Release build keeps
      # the strict list.
      string(APPEND simd_allowed "| V typeinfo (name )?for |W std::bad_alloc::bad_alloc\\(\\)$")
    endif()
    add_test(NAME simd_kernels_symbols
             COMMAND ${CMAKE_COMMAND} -DNM=${CMAKE_NM}
                     "-DOBJECTS=$<TARGET_OBJECTS:rigless_simd_avx2>;$<TARGET_OBJECTS:rigless_simd_avx512>"
                     "-DALLOWED=${simd_allowed}"
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/check_simd_symbols.cmake)
  endif()
endif()

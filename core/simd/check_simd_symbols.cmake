# ctest simd_kernels_symbols: every external symbol an instruction-set copy of
# simd_kernels_impl.cc defines must be its own (its table, or Eigen under the renamed
# namespace). Anything else (say a std:: template instantiated with AVX-512 code) could be
# picked by the linker for the whole program and crash CPUs without it.
# Usage: cmake -DNM=nm -DOBJECTS="a.o;b.o" -DALLOWED="regex" -P check_simd_symbols.cmake
foreach(object IN LISTS OBJECTS)
  execute_process(COMMAND ${NM} -C -g --defined-only ${object} OUTPUT_VARIABLE listing
                  RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${NM} failed on ${object}")
  endif()
  string(REPLACE "\n" ";" lines "${listing}")
  foreach(line IN LISTS lines)
    if(line STREQUAL "" OR line MATCHES "${ALLOWED}")
      continue()
    endif()
    message(FATAL_ERROR "${object} exports a symbol outside its copy's namespaces: ${line}")
  endforeach()
  message(STATUS "${object}: only its own symbols")
endforeach()

# ThreadSanitizer builds (RIGLESS_TSAN, the tsan preset): every executable links the
# interposed absl::Mutex members of tests/tsan/absl_mutex_annotations.cc, which announce the
# mutex's acquires and releases to TSan (Debian's Abseil is uninstrumented; that file says
# why and what it leaves out). Executables only: the libraries stay as they are installed.
# Included at the end of the top-level CMakeLists.txt, once every target exists.
if(NOT RIGLESS_TSAN)
  return()
endif()

add_library(rigless_tsan_absl_mutex OBJECT ${CMAKE_SOURCE_DIR}/tests/tsan/absl_mutex_annotations.cc)
target_link_libraries(rigless_tsan_absl_mutex PUBLIC absl::synchronization ${CMAKE_DL_LIBS})
# Run by scripts/test-sanitized-service: no report for ordered accesses, a report for a race.
add_executable(absl_mutex_annotations_check ${CMAKE_SOURCE_DIR}/tests/tsan/absl_mutex_annotations_check.cc)
target_link_libraries(absl_mutex_annotations_check PRIVATE absl::synchronization Threads::Threads)
rigless_target_warnings(absl_mutex_annotations_check)

function(rigless_tsan_annotate_executables directory)
  get_property(targets DIRECTORY ${directory} PROPERTY BUILDSYSTEM_TARGETS)
  foreach(target ${targets})
    get_target_property(type ${target} TYPE)
    if(type STREQUAL "EXECUTABLE")
      target_link_libraries(${target} PRIVATE rigless_tsan_absl_mutex)
    endif()
  endforeach()
  get_property(subdirectories DIRECTORY ${directory} PROPERTY SUBDIRECTORIES)
  foreach(subdirectory ${subdirectories})
    rigless_tsan_annotate_executables(${subdirectory})
  endforeach()
endfunction()
rigless_tsan_annotate_executables(${CMAKE_SOURCE_DIR})

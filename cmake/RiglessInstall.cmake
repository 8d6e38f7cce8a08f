# `cmake --install` puts the client library where find_package(rigless) finds it:
#   <prefix>/bin/{rigless,rigless-server}
#   <prefix>/include/rigless/...          headers (client/, core/, wire/, generated protos)
#   <prefix>/lib/librigless_*.a           static libraries
#   <prefix>/lib/cmake/rigless/           riglessConfig.cmake: imported target rigless::client
# examples/client_consumer is a project built against an installed tree (CI builds it).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set_target_properties(rigless_client PROPERTIES EXPORT_NAME client)
set_target_properties(rigless_core PROPERTIES EXPORT_NAME core)
set_target_properties(rigless_proto PROPERTIES EXPORT_NAME proto)
set_target_properties(rigless_wire PROPERTIES EXPORT_NAME wire)
set_target_properties(rigless_stb PROPERTIES EXPORT_NAME stb)

install(TARGETS rigless_client rigless_core rigless_proto rigless_wire rigless_stb
  EXPORT riglessTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION include/rigless)
install(TARGETS rigless rigless-server RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
foreach(folder core client wire)
  install(DIRECTORY ${CMAKE_SOURCE_DIR}/${folder}/ DESTINATION include/rigless/${folder}
    FILES_MATCHING PATTERN "*.h" PATTERN "internal" EXCLUDE)
endforeach()
install(DIRECTORY ${CMAKE_BINARY_DIR}/generated/ DESTINATION include/rigless
  FILES_MATCHING PATTERN "*.h")
install(FILES ${CMAKE_SOURCE_DIR}/models/default/model.safetensors
  DESTINATION ${CMAKE_INSTALL_DATADIR}/rigless/models/default)

install(EXPORT riglessTargets NAMESPACE rigless:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigless)
configure_package_config_file(${CMAKE_SOURCE_DIR}/cmake/riglessConfig.cmake.in
  ${CMAKE_BINARY_DIR}/riglessConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigless)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/riglessConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/riglessConfig.cmake ${CMAKE_BINARY_DIR}/riglessConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rigless)

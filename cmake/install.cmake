# cmake --install: the library, the public headers, the tools and a CMake package, so that a program finds it with
#   find_package(hyperskin REQUIRED)
#   target_link_libraries(app PRIVATE hyperskin::hyperskin)
include(CMakePackageConfigHelpers)

install(TARGETS hyperskin EXPORT hyperskinTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/include/hyperskin DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${PROJECT_BINARY_DIR}/include/hyperskin/version.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/hyperskin)
if(HYPERSKIN_BUILD_TOOLS)
  install(TARGETS hyperskin_cli hyperskin_bench RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

set(HYPERSKIN_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/hyperskin)
install(EXPORT hyperskinTargets NAMESPACE hyperskin:: DESTINATION ${HYPERSKIN_CMAKE_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/hyperskinConfig.cmake.in
  ${PROJECT_BINARY_DIR}/hyperskinConfig.cmake INSTALL_DESTINATION ${HYPERSKIN_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/hyperskinConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/hyperskinConfig.cmake ${PROJECT_BINARY_DIR}/hyperskinConfigVersion.cmake
  DESTINATION ${HYPERSKIN_CMAKE_DIR})

cmake_minimum_required(VERSION 3.18)
project(hyperskin VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(HYPERSKIN_TOP_LEVEL OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(HYPERSKIN_TOP_LEVEL ON)
endif()

option(HYPERSKIN_BUILD_TESTS "Build the GoogleTest suite" ${HYPERSKIN_TOP_LEVEL})
option(HYPERSKIN_BUILD_TOOLS "Build the hyperskin command-line tool" ON)
option(HYPERSKIN_WITH_DRACO "KHR_draco_mesh_compression (libdraco-dev)" ON)
option(HYPERSKIN_WITH_MESHOPT "EXT_meshopt_compression (libmeshoptimizer-dev)" ON)
option(HYPERSKIN_WERROR "Treat warnings as errors" OFF)
option(HYPERSKIN_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(HYPERSKIN_FUZZ "Build the libFuzzer targets in tests/fuzz (clang only; implies HYPERSKIN_SANITIZE)" OFF)

if(HYPERSKIN_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "HYPERSKIN_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++ (sudo apt-get install clang libclang-rt-14-dev libomp-dev)")
  endif()
  set(HYPERSKIN_SANITIZE ON)
  # Coverage instrumentation only where the fuzz target reaches (the importer: src/CMakeLists.txt and
  # tests/fuzz), so that a sanitizer build that also fuzzes (CI's build-asan) runs its tests at full speed.
endif()

list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(dependencies)
include(warnings)

add_subdirectory(src)
if(HYPERSKIN_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(HYPERSKIN_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(HYPERSKIN_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

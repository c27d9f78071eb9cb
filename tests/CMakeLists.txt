include(GoogleTest)

# One test file per src file; a file is added once it exists so stages can land one at a time.
set(HYPERSKIN_UNIT_TESTS
  import_test
  solve_vertex_test
  solve_als_test
  solve_simplex_test
  solve_weights_test
  solve_rigid_test
  solve_test
  quantize_test
  export_test
  report_test
  engine_test
  input_kinds_test
  keys_test
  normals_test
  residual_test
)
foreach(name ${HYPERSKIN_UNIT_TESTS})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${name}.cpp)
    add_executable(${name} ${name}.cpp)
    target_link_libraries(${name} PRIVATE hyperskin GTest::gtest_main TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json)
    target_compile_definitions(${name} PRIVATE
      HYPERSKIN_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
      HYPERSKIN_SAMPLES_DIR="${PROJECT_SOURCE_DIR}/samples")
    hyperskin_warnings(${name})
    # The harness, not the product: at -O1 it compiles in about half the time of Release's -O3 (export_test.cpp:
    # 36 s against 68 s on the 2-core machine; the test files were half of the Release build), and what the tests
    # run is the library's code, which keeps the build type's flags. In a sanitizer build (CI's build-asan: clang,
    # -O1) at -O0: export_test.cpp compiles in 34 s instead of 83 s, and the library it checks stays at -O1.
    if(HYPERSKIN_SANITIZE)
      target_compile_options(${name} PRIVATE -O0)
    else()
      target_compile_options(${name} PRIVATE $<$<CONFIG:Release,RelWithDebInfo,MinSizeRel>:-O1>)
    endif()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT OMP_WAIT_POLICY=passive)
  endif()
endforeach()

# residual_test sets the thread count (omp_set_num_threads) to check that it does not change the result.
if(TARGET residual_test)
  target_link_libraries(residual_test PRIVATE OpenMP::OpenMP_CXX)
endif()

# Command-line, validator and engine checks (tests/cli_test.cmake and friends) are added here.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/cli_tests.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli_tests.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli_solve_tests.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli_input_tests.cmake OPTIONAL)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli_blender_tests.cmake)
endif()

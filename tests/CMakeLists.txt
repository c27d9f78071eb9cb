include(GoogleTest)

# Test labels (ctest -L / -LE):
#   unit       GoogleTest executables of one stage each (seconds per test)
#   engine     three.js plays the output (engine_test; needs node and `npm ci`)
#   cli        the command-line tool, through support/run_cli.cmake
#   slow       whole-sample runs of the command-line tool
#   long       solves that take about a minute under the sanitizers and read or write nothing the other tests
#              do not (GoogleTest files *_long_test.cpp and a few command-line tests)
#   validator  the Khronos glTF validator on an input or output (needs node and `npm ci`)
#   blender    Blender plays the output (where Debian's blender and python3-numpy are installed)
#   agree      three.js, Blender and hyperskin play each output at its keys and at 240 Hz and agree
#              (engine/agreement_tests.cmake; with engine, and blender where Blender plays)
#   bench      hyperskin-bench
#   sanitize   what the sanitizer build (.ci/run, HYPERSKIN_SANITIZE) runs: the stages that read and write
#              files (glTF reading and decoding, import, export, report), quantization, the input kinds and
#              the command-line tests that are neither slow, long, bench nor blender. The target
#              sanitize_tests builds exactly what these tests run.
add_custom_target(sanitize_tests)

# hyperskin_test(FOLDER/NAME [LABELS label...] [LIBRARIES library...]): the GoogleTest executable NAME from
# FOLDER/NAME.cpp, one CTest test per TEST, labelled LABELS.
function(hyperskin_test path)
  cmake_parse_arguments(PARSE_ARGV 1 T "" "" "LABELS;LIBRARIES")
  get_filename_component(name ${path} NAME)
  add_executable(${name} ${path}.cpp)
  target_link_libraries(${name} PRIVATE hyperskin GTest::gtest_main TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json
                        ${T_LIBRARIES})
  # "support/helpers.h" from tests/; the stage tests reach the library's internal headers (gltf/, solve/) too.
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src)
  target_compile_definitions(${name} PRIVATE
    HYPERSKIN_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
    HYPERSKIN_SAMPLES_DIR="${PROJECT_SOURCE_DIR}/samples")
  hyperskin_warnings(${name})
  # The harness, not the product: it compiles at -O1 in Release (about half the time of -O3) and at -O0 in a
  # sanitizer build, while the library code the tests run keeps the build type's flags.
  if(HYPERSKIN_SANITIZE)
    target_compile_options(${name} PRIVATE -O0)
  else()
    target_compile_options(${name} PRIVATE $<$<CONFIG:Release,RelWithDebInfo,MinSizeRel>:-O1>)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_LIST ${name}_TESTS
    PROPERTIES ENVIRONMENT OMP_WAIT_POLICY=passive)
  # gtest_discover_tests passes its PROPERTIES on as a flat list, which splits a list of labels; so the labels are
  # set by a file that CTest reads after the discovered tests (TEST_INCLUDE_FILES run in the order added).
  set(labels_file ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake)
  file(WRITE ${labels_file}
    "if(${name}_TESTS)\n  set_tests_properties(\${${name}_TESTS} PROPERTIES LABELS \"${T_LABELS}\")\nendif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${labels_file})
  if("sanitize" IN_LIST T_LABELS)
    add_dependencies(sanitize_tests ${name})
  endif()
endfunction()

# One test file per source file (src/<stage>/<file>.cpp -> tests/<stage>/<file>_test.cpp), each under about
# 1,000 lines; a source file with many concerns has one test file per concern.
hyperskin_test(gltf/decompress_test LABELS unit sanitize)
hyperskin_test(gltf/validate_test LABELS unit sanitize)

hyperskin_test(import/import_gltf_test LABELS unit sanitize)
hyperskin_test(import/import_obj_test LABELS unit sanitize)
hyperskin_test(import/input_kinds_test LABELS unit sanitize)
hyperskin_test(import/input_kinds_long_test LABELS unit long)

hyperskin_test(solve/solve_vertex_test LABELS unit)
hyperskin_test(solve/solve_als_test LABELS unit)
hyperskin_test(solve/solve_simplex_test LABELS unit)
hyperskin_test(solve/solve_weights_test LABELS unit)
hyperskin_test(solve/solve_rigid_test LABELS unit)
hyperskin_test(solve/solve_test LABELS unit)

hyperskin_test(fit/quantize_test LABELS unit sanitize)
hyperskin_test(fit/normals_test LABELS unit)
hyperskin_test(fit/keys_test LABELS unit)
# residual_test sets the thread count (omp_set_num_threads) to check that it does not change the result.
hyperskin_test(fit/residual_test LABELS unit LIBRARIES OpenMP::OpenMP_CXX)

hyperskin_test(export/export_skin_test LABELS unit sanitize)
hyperskin_test(export/export_document_test LABELS unit sanitize)
hyperskin_test(export/export_compression_test LABELS unit sanitize)
hyperskin_test(export/export_buffers_test LABELS unit sanitize)
hyperskin_test(export/export_kept_test LABELS unit sanitize)
hyperskin_test(export/export_long_test LABELS unit long)

hyperskin_test(report/report_test LABELS unit sanitize)

hyperskin_test(pipeline/pipeline_test LABELS unit sanitize)
hyperskin_test(pipeline/faults_test LABELS unit sanitize)

hyperskin_test(engine/engine_test LABELS engine)

# hyperskin's own evaluation of a file in the playback format of support/three_playback.mjs, for the engine-agreement
# tests (engine/agreement_tests.cmake).
add_executable(hyperskin_sample_playback support/sample_playback.cpp)
target_link_libraries(hyperskin_sample_playback PRIVATE hyperskin TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json)
target_include_directories(hyperskin_sample_playback PRIVATE ${PROJECT_SOURCE_DIR}/src)
hyperskin_warnings(hyperskin_sample_playback)

# Runs a command and signals it, removes a file under it or limits its file size at a moment of its run, then
# checks its exit code and the files it left (cli/fault_tests.cmake).
add_executable(hyperskin_fault_run support/fault_run.cpp)
target_compile_features(hyperskin_fault_run PRIVATE cxx_std_17)
hyperskin_warnings(hyperskin_fault_run)

# The include rules of docs/architecture.md.
add_test(NAME architecture COMMAND ${CMAKE_COMMAND} -DSOURCE=${PROJECT_SOURCE_DIR}
         -P ${CMAKE_CURRENT_SOURCE_DIR}/architecture/check_includes.cmake)
set_tests_properties(architecture PROPERTIES LABELS "unit")

# The installed package: a program of its own (examples/consumer) finds it, links it, and writes what the command
# line writes.
if(HYPERSKIN_INSTALL AND TARGET hyperskin_cli)
  add_test(NAME install.consumer COMMAND ${CMAKE_COMMAND} -DSOURCE=${PROJECT_SOURCE_DIR} -DBUILD=${PROJECT_BINARY_DIR}
           -DWORK=${CMAKE_CURRENT_BINARY_DIR}/install-consumer -DCLI=$<TARGET_FILE:hyperskin_cli>
           -P ${CMAKE_CURRENT_SOURCE_DIR}/install/consumer_test.cmake)
  set_tests_properties(install.consumer PROPERTIES LABELS "install" TIMEOUT 600)
endif()

# Command-line, validator and Blender checks: hyperskin_cli_test() (support/cli_test.cmake) and its callers.
if(TARGET hyperskin_cli)
  add_dependencies(sanitize_tests hyperskin_cli)
  include(${CMAKE_CURRENT_SOURCE_DIR}/support/cli_test.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli/cli_tests.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli/solve_tests.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli/input_tests.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli/choice_tests.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cli/fault_tests.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/engine/blender_tests.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/engine/agreement_tests.cmake)
  # samples/README.md's expected numbers are what the tool gives.
  if(HYPERSKIN_NODE)
    add_test(NAME cli.sample_numbers
             COMMAND ${HYPERSKIN_NODE} ${PROJECT_SOURCE_DIR}/tools/sample_numbers.mjs $<TARGET_FILE:hyperskin_cli> --check)
    set_tests_properties(cli.sample_numbers PROPERTIES LABELS "cli;slow")
  endif()
endif()

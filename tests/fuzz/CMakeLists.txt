# libFuzzer target for the importer (clang only; see tests/fuzz/run_fuzz.sh). On its own (run_fuzz.sh's build, no
# tests) it compiles src/import.cpp and src/import_compressed.cpp itself instead of linking the hyperskin library,
# so a fuzz build does not compile the solver with the sanitizers (minutes on 2 cores); the importer needs no other
# file of src/. With
# HYPERSKIN_WITH_MESHOPT / HYPERSKIN_WITH_DRACO the compressed-input decoders are fuzzed too.
# Where the tests are built too (CI's sanitizer build, -DHYPERSKIN_FUZZ=ON), the library's objects are compiled
# anyway and it links them instead of compiling the importer a second time.
if(HYPERSKIN_BUILD_TESTS)
  add_executable(fuzz_import fuzz_import.cpp)
  target_link_libraries(fuzz_import PRIVATE hyperskin)
else()
  add_executable(fuzz_import fuzz_import.cpp ${PROJECT_SOURCE_DIR}/src/import.cpp
                 ${PROJECT_SOURCE_DIR}/src/import_compressed.cpp)
endif()
target_compile_features(fuzz_import PRIVATE cxx_std_17)
target_include_directories(fuzz_import PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(fuzz_import PRIVATE Eigen3::Eigen TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json
                      OpenMP::OpenMP_CXX)
target_compile_definitions(fuzz_import PRIVATE EIGEN_DONT_PARALLELIZE)
if(HYPERSKIN_WITH_DRACO)
  target_link_libraries(fuzz_import PRIVATE draco::draco)
  target_compile_definitions(fuzz_import PRIVATE HYPERSKIN_WITH_DRACO)
endif()
if(HYPERSKIN_WITH_MESHOPT)
  target_link_libraries(fuzz_import PRIVATE meshoptimizer::meshoptimizer)
  target_compile_definitions(fuzz_import PRIVATE HYPERSKIN_WITH_MESHOPT)
endif()
target_compile_options(fuzz_import PRIVATE -fsanitize=fuzzer)
target_link_options(fuzz_import PRIVATE -fsanitize=fuzzer)
hyperskin_warnings(fuzz_import)

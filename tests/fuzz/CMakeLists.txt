# libFuzzer target for the importer (clang only; see tests/fuzz/run_fuzz.sh), linked from the library's objects,
# of which only the glTF reader carries the coverage instrumentation (src/CMakeLists.txt). With
# HYPERSKIN_WITH_MESHOPT / HYPERSKIN_WITH_DRACO the compressed-input decoders are fuzzed too.
add_executable(fuzz_import fuzz_import.cpp)
target_link_libraries(fuzz_import PRIVATE hyperskin)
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

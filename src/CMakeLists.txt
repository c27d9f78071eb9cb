add_library(hyperskin STATIC
  import.cpp
  import_compressed.cpp
  solve_vertex.cpp
  solve_als.cpp
  solve_simplex.cpp
  solve_weights.cpp
  solve_rigid.cpp
  solve.cpp
  quantize.cpp
  normals.cpp
  residual.cpp
  export.cpp
  compress_draco.cpp
  compress_meshopt.cpp
  report.cpp
  match.cpp
  keys.cpp
  ground_truth.cpp
  threads.cpp
)
target_compile_features(hyperskin PUBLIC cxx_std_17)
target_include_directories(hyperskin PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hyperskin
  PUBLIC Eigen3::Eigen
  PRIVATE TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX)
# Eigen stays single-threaded: our own loops run in fixed chunks so results do not depend on threads.
target_compile_definitions(hyperskin PRIVATE EIGEN_DONT_PARALLELIZE)
if(HYPERSKIN_WITH_DRACO)
  target_link_libraries(hyperskin PRIVATE draco::draco)
  target_compile_definitions(hyperskin PUBLIC HYPERSKIN_WITH_DRACO)
endif()
if(HYPERSKIN_WITH_MESHOPT)
  target_link_libraries(hyperskin PRIVATE meshoptimizer::meshoptimizer)
  target_compile_definitions(hyperskin PUBLIC HYPERSKIN_WITH_MESHOPT)
endif()
hyperskin_warnings(hyperskin)
# The sanitizer build (CI's build-asan) runs one test of the residual-target fit, cli.compress.residual_targets (25 s;
# its unit tests and ExportOptions.QuantizedResidualTargetsAreWholePositionUnits, 38 s there, run in the Release
# build): at -O1 with ASan its Eigen code took 87 s of the CI's two cores to compile, at -O0 37 s.
if(HYPERSKIN_SANITIZE)
  set_source_files_properties(residual.cpp PROPERTIES COMPILE_OPTIONS -O0)
endif()
# A fuzzing build (HYPERSKIN_FUZZ) guides libFuzzer by the coverage of the importer, which tests/fuzz/fuzz_import
# drives; the rest of the library is not instrumented.
if(HYPERSKIN_FUZZ)
  set_source_files_properties(import.cpp import_compressed.cpp PROPERTIES COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
endif()

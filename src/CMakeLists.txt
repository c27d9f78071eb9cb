# The library, grouped by pipeline stage (docs/architecture.md says which folder may include which).
configure_file(${PROJECT_SOURCE_DIR}/cmake/version.h.in ${PROJECT_BINARY_DIR}/include/hyperskin/version.h @ONLY)

add_library(hyperskin STATIC
  pipeline.cpp
  compare.cpp
  util/threads.cpp
  util/range_finder.cpp
  util/rotation.cpp
  gltf/decompress.cpp
  gltf/meshopt_codec.cpp
  gltf/draco_codec.cpp
  gltf/accessors.cpp
  gltf/uri.cpp
  gltf/names.cpp
  gltf/accessor_view.cpp
  gltf/write.cpp
  gltf/load.cpp
  gltf/json_checks.cpp
  gltf/validate_accessors.cpp
  gltf/validate_objects.cpp
  import/import_gltf.cpp
  import/animation.cpp
  import/primitives.cpp
  import/instances.cpp
  import/evaluate.cpp
  import/obj.cpp
  solve/solve_vertex.cpp
  solve/solve_als.cpp
  solve/solve_simplex.cpp
  solve/solve_weights.cpp
  solve/solve_rigid.cpp
  solve/solve.cpp
  fit/quantize.cpp
  fit/normals.cpp
  fit/normal_targets.cpp
  fit/residual.cpp
  fit/keys.cpp
  export/export_gltf.cpp
  export/nodes.cpp
  export/geometry.cpp
  export/kept_geometry.cpp
  export/bones.cpp
  export/skin.cpp
  export/animation.cpp
  export/targets.cpp
  export/buffers.cpp
  export/images.cpp
  export/compression.cpp
  report/report.cpp
  report/match.cpp
  report/ground_truth.cpp
)
add_library(hyperskin::hyperskin ALIAS hyperskin)
set_target_properties(hyperskin PROPERTIES EXPORT_NAME hyperskin)
target_compile_features(hyperskin PUBLIC cxx_std_17)
target_include_directories(hyperskin
  PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hyperskin
  PUBLIC Eigen3::Eigen
  PRIVATE TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX)
# Eigen stays single-threaded: our own loops run in fixed chunks so results do not depend on threads.
target_compile_definitions(hyperskin PRIVATE EIGEN_DONT_PARALLELIZE)
# The optional codecs. The definitions reach the tests and tools of this build tree, not the installed package:
# an installed program asks compressionAvailable() instead.
if(HYPERSKIN_WITH_DRACO)
  target_link_libraries(hyperskin PRIVATE draco::draco)
  target_compile_definitions(hyperskin PUBLIC $<BUILD_INTERFACE:HYPERSKIN_WITH_DRACO>)
endif()
if(HYPERSKIN_WITH_MESHOPT)
  target_link_libraries(hyperskin PRIVATE meshoptimizer::meshoptimizer)
  target_compile_definitions(hyperskin PUBLIC $<BUILD_INTERFACE:HYPERSKIN_WITH_MESHOPT>)
endif()
hyperskin_warnings(hyperskin)
# In the sanitizer build the residual-target fit compiles at -O0: its Eigen code is most of that build's
# compile time at -O1, and its sanitizer test reads and writes what the faster tests cover.
if(HYPERSKIN_SANITIZE)
  set_source_files_properties(fit/residual.cpp PROPERTIES COMPILE_OPTIONS -O0)
endif()
# A fuzzing build (HYPERSKIN_FUZZ) guides libFuzzer by the coverage of the glTF reader, which
# tests/fuzz/fuzz_import drives; the rest of the library is not instrumented.
if(HYPERSKIN_FUZZ)
  set_source_files_properties(gltf/decompress.cpp gltf/accessors.cpp gltf/uri.cpp gltf/names.cpp gltf/load.cpp
    gltf/json_checks.cpp gltf/validate_accessors.cpp gltf/validate_objects.cpp import/import_gltf.cpp
    import/animation.cpp import/primitives.cpp import/instances.cpp import/evaluate.cpp
    PROPERTIES COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
endif()

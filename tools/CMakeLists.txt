# The command-line tool. It is written to the top of the build folder (build/hyperskin), so every
# command in the README and in the tests (tests/cli/) finds it in one place.
add_executable(hyperskin_cli hyperskin.cpp)
set_target_properties(hyperskin_cli PROPERTIES
  OUTPUT_NAME hyperskin
  RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_link_libraries(hyperskin_cli PRIVATE hyperskin CLI11::CLI11 nlohmann_json::nlohmann_json)
hyperskin_warnings(hyperskin_cli)

# hyperskin-bench: the whole pipeline over every .glb/.gltf of a folder, one TSV row per file (built by
# default, not run by ctest except for a smoke test). Written next to build/hyperskin as build/hyperskin-bench.
add_executable(hyperskin_bench bench.cpp)
set_target_properties(hyperskin_bench PROPERTIES
  OUTPUT_NAME hyperskin-bench
  RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_link_libraries(hyperskin_bench PRIVATE hyperskin CLI11::CLI11)
hyperskin_warnings(hyperskin_bench)

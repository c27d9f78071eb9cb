# A program that links the installed hyperskin package:
#   cmake --install build --prefix PREFIX
#   cmake -S examples/consumer -B build-consumer -DCMAKE_PREFIX_PATH=PREFIX && cmake --build build-consumer
#   build-consumer/consumer samples/tentacle.glb out.glb
cmake_minimum_required(VERSION 3.18)
project(hyperskin_consumer LANGUAGES CXX)

find_package(hyperskin REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE hyperskin::hyperskin)

# The installed package works for a program of its own: `cmake --install` into a fresh prefix, examples/consumer
# configured with find_package(hyperskin) against it, built, run on the sample, and its output compared byte for
# byte with the command line's.
#   cmake -DSOURCE=... -DBUILD=... -DWORK=... -DCLI=... -P consumer_test.cmake
foreach(v SOURCE BUILD WORK CLI)
  if(NOT DEFINED ${v})
    message(FATAL_ERROR "consumer_test.cmake: -D${v}=... is required")
  endif()
endforeach()
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE code OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT code EQUAL 0)
    string(REPLACE ";" " " line "${ARGN}")
    message(FATAL_ERROR "failed (${code}): ${line}\n${out}\n${err}")
  endif()
endfunction()

run(${CMAKE_COMMAND} --install ${BUILD} --prefix ${WORK}/prefix)
foreach(installed include/hyperskin/hyperskin.h include/hyperskin/stages.h include/hyperskin/version.h bin/hyperskin)
  if(NOT EXISTS ${WORK}/prefix/${installed})
    message(FATAL_ERROR "not installed: ${installed}")
  endif()
endforeach()
run(${CMAKE_COMMAND} -S ${SOURCE}/examples/consumer -B ${WORK}/consumer -DCMAKE_PREFIX_PATH=${WORK}/prefix
    -DCMAKE_BUILD_TYPE=Release)
run(${CMAKE_COMMAND} --build ${WORK}/consumer)
run(${WORK}/consumer/consumer ${SOURCE}/samples/tentacle.glb ${WORK}/consumer.glb)
run(${CLI} compress ${SOURCE}/samples/tentacle.glb -o ${WORK}/cli.glb -q)
execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${WORK}/consumer.glb ${WORK}/cli.glb RESULT_VARIABLE differ)
if(NOT differ EQUAL 0)
  message(FATAL_ERROR "the consumer's output differs from the command line's")
endif()
message(STATUS "consumer output equals the command line's byte for byte")

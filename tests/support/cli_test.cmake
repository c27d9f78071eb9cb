# hyperskin tests: hyperskin_cli_test(), the command-line test of cli/*.cmake and engine/blender_tests.cmake
# (included by tests/CMakeLists.txt), and what they share: ${SAMPLES}, ${DATA}, ${OUT} (<build>/tests/cli, where
# outputs go) and ${HYPERSKIN_VALIDATE} (the Khronos validator command, empty without node or `npm ci`).
set(HYPERSKIN_CLI_OUT ${CMAKE_CURRENT_BINARY_DIR}/cli)
file(MAKE_DIRECTORY ${HYPERSKIN_CLI_OUT})
set(SAMPLES ${PROJECT_SOURCE_DIR}/samples)
set(DATA ${CMAKE_CURRENT_SOURCE_DIR}/data)
set(OUT ${HYPERSKIN_CLI_OUT})

find_program(HYPERSKIN_NODE node)
set(HYPERSKIN_VALIDATE "")
if(HYPERSKIN_NODE AND EXISTS ${PROJECT_SOURCE_DIR}/node_modules/gltf-validator)
  set(HYPERSKIN_VALIDATE ${HYPERSKIN_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/support/validate.mjs)
else()
  message(STATUS "hyperskin: glTF validator checks off (run `npm ci` in ${PROJECT_SOURCE_DIR}, then re-run cmake)")
endif()

# hyperskin_cli_test(NAME ARGS a b ... [EXIT n] [STDOUT re...] [STDERR re...] [STDOUT_NOT re...]
#   [STDERR_NOT re...] [REMOVE path...] [ABSENT path...] [PRESENT path...] [TRUNCATE src dst bytes]
#   [JSON file key op value ...] [JSON_SAME file1 file2 key...] [LABELS l...] [SETUP fixture]
#   [REQUIRES fixture...] [TIMEOUT s] [COMMAND prog args...])
# The test cli.NAME runs `hyperskin ARGS` (or COMMAND) through support/run_cli.cmake, which checks the exit code,
# stdout/stderr and the files left behind. Labels: `cli`, LABELS, and `sanitize` unless LABELS has slow, long,
# bench or blender (tests/CMakeLists.txt says what each means).
function(hyperskin_cli_test name)
  cmake_parse_arguments(PARSE_ARGV 1 T "" "EXIT;SETUP;TIMEOUT"
    "ARGS;STDOUT;STDERR;STDOUT_NOT;STDERR_NOT;REMOVE;ABSENT;PRESENT;TRUNCATE;JSON;JSON_SAME;LABELS;REQUIRES;COMMAND")
  if(T_COMMAND)
    set(command ${T_COMMAND})
  else()
    set(command $<TARGET_FILE:hyperskin_cli> ${T_ARGS})
  endif()
  string(REPLACE ";" "@@" command "${command}")
  set(defines -DCOMMAND=${command})
  if(DEFINED T_EXIT)
    list(APPEND defines -DEXIT=${T_EXIT})
  endif()
  foreach(v STDOUT STDERR STDOUT_NOT STDERR_NOT REMOVE ABSENT PRESENT TRUNCATE JSON JSON_SAME)
    if(T_${v})
      string(REPLACE ";" "@@" joined "${T_${v}}")
      list(APPEND defines "-D${v}=${joined}")
    endif()
  endforeach()
  add_test(NAME cli.${name} COMMAND ${CMAKE_COMMAND} ${defines} -P ${CMAKE_CURRENT_SOURCE_DIR}/support/run_cli.cmake)
  set(timeout 60)
  if(T_TIMEOUT)
    set(timeout ${T_TIMEOUT})
  endif()
  set(labels cli ${T_LABELS})  # unquoted: a quoted "slow;validator" arrives as one escaped argument
  set(sanitize ON)
  foreach(label slow long bench blender)
    if(label IN_LIST labels)
      set(sanitize OFF)
    endif()
  endforeach()
  if(sanitize)
    list(APPEND labels sanitize)
  endif()
  set_property(TEST cli.${name} PROPERTY TIMEOUT ${timeout})
  set_property(TEST cli.${name} PROPERTY LABELS ${labels})
  if(T_SETUP)
    set_property(TEST cli.${name} PROPERTY FIXTURES_SETUP ${T_SETUP})
  endif()
  if(T_REQUIRES)
    set_property(TEST cli.${name} PROPERTY FIXTURES_REQUIRED ${T_REQUIRES})
  endif()
endfunction()

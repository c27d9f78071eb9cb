# hyperskin tests: the command line where files or the run fail it, early or late. Paths are checked before any
# work; the output and the JSON report are put in place by renames at the very end, so that whatever fails (the
# write, the report, a signal) the paths are as they were and no temporary file is left; reads stay inside the
# input's folder once symbolic links are followed; what the input holds is shown at a readable length. Included by
# tests/CMakeLists.txt after support/cli_test.cmake. support/fault_run.cpp (hyperskin_fault_run) runs the commands
# that are signalled, have a folder removed under them, or run under a file-size limit, and checks what they left.
set(FAULT_RUN $<TARGET_FILE:hyperskin_fault_run>)
set(HYPERSKIN $<TARGET_FILE:hyperskin_cli>)
add_dependencies(sanitize_tests hyperskin_fault_run)
set(FAULTS ${OUT}/faults)
file(MAKE_DIRECTORY ${FAULTS})

# --- paths checked before any work: no stage runs (no "import:" line) and nothing is written ---------
hyperskin_cli_test(fault_output_in_proc
  ARGS compress ${SAMPLES}/tentacle.glb -o /proc/out.glb
  EXIT 4 STDERR "^Error: /proc/out\\.glb: folder '/proc' takes no new files: [^\n]+\n$" STDERR_NOT "import:")
file(MAKE_DIRECTORY ${FAULTS}/folder.glb)
hyperskin_cli_test(fault_output_is_folder
  ARGS compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/folder.glb
  EXIT 4 STDERR "^Error: [^\n]*folder\\.glb: is a folder, expected a file name\n$" STDERR_NOT "import:")
# A report that cannot be written: found before the solve, and the output that was there stays byte-identical.
hyperskin_cli_test(fault_report_in_proc_keeps_output
  COMMAND ${FAULT_RUN} --mkdir ${FAULTS}/proc --seed ${SAMPLES}/tentacle.glb ${FAULTS}/proc/out.glb --exit 4
          --no-temp ${FAULTS}/proc --
          ${HYPERSKIN} compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/proc/out.glb --report /proc/r.json
  EXIT 0 STDERR "^Error: /proc/r\\.json: cannot write the report: folder '/proc' takes no new files" "fault_run: ok"
  STDERR_NOT "import:")
hyperskin_cli_test(fault_report_json_in_proc
  ARGS report ${SAMPLES}/tentacle.glb ${SAMPLES}/tentacle.glb --json /proc/r.json
  EXIT 4 STDERR "^Error: /proc/r\\.json: cannot write the report: folder '/proc' takes no new files")
# A folder without write permission stops only other users than root, who writes to it anyway.
execute_process(COMMAND id -u OUTPUT_VARIABLE hyperskin_uid OUTPUT_STRIP_TRAILING_WHITESPACE)
if(NOT hyperskin_uid STREQUAL "0")
  file(MAKE_DIRECTORY ${FAULTS}/read-only)
  execute_process(COMMAND chmod 555 ${FAULTS}/read-only)
  hyperskin_cli_test(fault_output_folder_read_only
    ARGS compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/read-only/out.glb
    EXIT 4 STDERR "^Error: [^\n]*out\\.glb: folder '[^']*read-only' takes no new files: Permission denied"
    STDERR_NOT "import:" ABSENT ${FAULTS}/read-only/out.glb)
  hyperskin_cli_test(fault_report_folder_read_only
    ARGS compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/ro-out.glb --report ${FAULTS}/read-only/r.json
    EXIT 4 STDERR "^Error: [^\n]*r\\.json: cannot write the report: folder '[^']*read-only' takes no new files"
    STDERR_NOT "import:" REMOVE ${FAULTS}/ro-out.glb ABSENT ${FAULTS}/ro-out.glb)
endif()

# --- late failures: after the whole solve, every path stays as it was --------------------------------
# The report's folder removed during the solve: the report cannot be written after it (exit 4), and the output
# that was there is byte-identical, with no temporary file beside it.
hyperskin_cli_test(fault_report_fails_late_keeps_output
  COMMAND ${FAULT_RUN} --mkdir ${FAULTS}/late --mkdir ${FAULTS}/late/report
          --seed ${SAMPLES}/tentacle.glb ${FAULTS}/late/out.glb --after "solve:" --remove ${FAULTS}/late/report
          --exit 4 --no-temp ${FAULTS}/late --
          ${HYPERSKIN} compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/late/out.glb
          --report ${FAULTS}/late/report/r.json --bones 4 --iterations 20
  EXIT 0 STDERR "late/report/r\\.json: cannot write the report: " "fault_run: ok")
# The output cannot be written (a file-size limit of 10 KB, below its 26 KB; the report has 2 KB): the old output
# and the old report both stay.
hyperskin_cli_test(fault_output_write_fails_keeps_both
  COMMAND ${FAULT_RUN} --mkdir ${FAULTS}/fsize --seed ${SAMPLES}/tentacle.glb ${FAULTS}/fsize/out.glb
          --seed ${PROJECT_SOURCE_DIR}/package.json ${FAULTS}/fsize/r.json --fsize 10000 --exit 4
          --no-temp ${FAULTS}/fsize --
          ${HYPERSKIN} compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/fsize/out.glb --report ${FAULTS}/fsize/r.json
          --bones 4 --iterations 20
  EXIT 0 STDERR "fsize/out\\.glb: could not write: File too large" "fault_run: ok")
# Success writes both files and leaves nothing else beside them.
hyperskin_cli_test(fault_success_leaves_no_temporary_file
  COMMAND ${FAULT_RUN} --mkdir ${FAULTS}/ok --exit 0 --no-temp ${FAULTS}/ok --
          ${HYPERSKIN} compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/ok/out.glb --report ${FAULTS}/ok/r.json
          --bones 4 --iterations 20 -q
  EXIT 0 STDOUT "wrote [^\n]*ok/out\\.glb" STDERR "fault_run: ok" PRESENT ${FAULTS}/ok/out.glb ${FAULTS}/ok/r.json
  JSON ${FAULTS}/ok/r.json bones EQUAL 4)

# --- signals: SIGINT and SIGTERM end the run within a few seconds, exit 130 / 143, nothing written ----
hyperskin_cli_test(fault_sigterm_in_solve
  COMMAND ${FAULT_RUN} --mkdir ${FAULTS}/term --seed ${SAMPLES}/tentacle.glb ${FAULTS}/term/out.glb
          --after "solve:" --signal TERM --within-ms 5000 --exit 143 --no-temp ${FAULTS}/term
          --absent ${FAULTS}/term/r.json --
          ${HYPERSKIN} compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/term/out.glb --report ${FAULTS}/term/r.json
  EXIT 0 STDERR "term/out\\.glb: not written: interrupted by SIGTERM" "fault_run: ok")
hyperskin_cli_test(fault_sigint_after_import
  COMMAND ${FAULT_RUN} --mkdir ${FAULTS}/int --seed ${SAMPLES}/tentacle.glb ${FAULTS}/int/out.glb
          --after "import:" --signal INT --within-ms 5000 --exit 130 --no-temp ${FAULTS}/int --
          ${HYPERSKIN} compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/int/out.glb
  EXIT 0 STDERR "int/out\\.glb: not written: interrupted by SIGINT" "fault_run: ok")
# --quiet prints no stage to wait for: the signal comes half a second into a solve of several seconds, and is
# still seen at once (the progress callback is installed all the same).
hyperskin_cli_test(fault_sigterm_quiet
  COMMAND ${FAULT_RUN} --mkdir ${FAULTS}/quiet --seed ${SAMPLES}/tentacle.glb ${FAULTS}/quiet/out.glb
          --delay-ms 500 --signal TERM --within-ms 3000 --exit 143 --no-temp ${FAULTS}/quiet --
          ${HYPERSKIN} compress ${SAMPLES}/tentacle.glb -o ${FAULTS}/quiet/out.glb --bones 64 -q
  EXIT 0 STDERR "quiet/out\\.glb: not written: interrupted by SIGTERM" "fault_run: ok")

# --- reads stay inside the input's folder once symbolic links are followed ---------------------------
# One static point; its image (or buffer) is the file named by @URI@ beside it.
set(fault_point "{\"asset\":{\"version\":\"2.0\"},@IMAGES@\"buffers\":[{\"byteLength\":12,\"uri\":\"@BUFFER@\"}],\
\"bufferViews\":[{\"buffer\":0,\"byteLength\":12}],\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":1,\
\"type\":\"VEC3\",\"min\":[0,0,0],\"max\":[0,0,0]}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],\
\"nodes\":[{\"mesh\":0}],\"scenes\":[{\"nodes\":[0]}]}")
set(fault_zeros "data:application/octet-stream;base64,AAAAAAAAAAAAAAAA")
set(LINKS ${FAULTS}/links)
file(REMOVE_RECURSE ${LINKS})
file(MAKE_DIRECTORY ${LINKS})
string(REPLACE "@IMAGES@" "\"images\":[{\"uri\":\"texture.png\"}]," image_gltf "${fault_point}")
string(REPLACE "@BUFFER@" "${fault_zeros}" image_gltf "${image_gltf}")
file(WRITE ${LINKS}/image.gltf "${image_gltf}")
file(CREATE_LINK /etc/passwd ${LINKS}/texture.png SYMBOLIC)
string(REPLACE "@IMAGES@" "" buffer_gltf "${fault_point}")
string(REPLACE "@BUFFER@" "data.bin" buffer_gltf "${buffer_gltf}")
file(WRITE ${LINKS}/buffer.gltf "${buffer_gltf}")
file(CREATE_LINK /etc/passwd ${LINKS}/data.bin SYMBOLIC)
string(REPLACE "@IMAGES@" "\"images\":[{\"uri\":\"alias.png\"}]," alias_gltf "${fault_point}")
string(REPLACE "@BUFFER@" "${fault_zeros}" alias_gltf "${alias_gltf}")
file(WRITE ${LINKS}/alias.gltf "${alias_gltf}")
file(WRITE ${LINKS}/real.png "an image")
file(CREATE_LINK real.png ${LINKS}/alias.png SYMBOLIC)
hyperskin_cli_test(fault_image_link_leads_outside
  ARGS compress ${LINKS}/image.gltf -o ${FAULTS}/link-image.glb
  EXIT 2 STDERR "^Error: [^\n]*image\\.gltf: image 0: uri 'texture\\.png' leads to '/etc/passwd' \\(through a symbolic link\\), outside the input's folder '[^']*links'; only files inside it are read\n$"
  REMOVE ${FAULTS}/link-image.glb ABSENT ${FAULTS}/link-image.glb)
hyperskin_cli_test(fault_buffer_link_leads_outside
  ARGS compress ${LINKS}/buffer.gltf -o ${FAULTS}/link-buffer.glb
  EXIT 2 STDERR "^Error: [^\n]*buffer\\.gltf: buffer 0: uri 'data\\.bin' leads to '/etc/passwd' \\(through a symbolic link\\)"
  REMOVE ${FAULTS}/link-buffer.glb ABSENT ${FAULTS}/link-buffer.glb)
# A link that stays inside the folder is read.
hyperskin_cli_test(fault_link_inside_is_read
  ARGS compress ${LINKS}/alias.gltf -o ${FAULTS}/link-alias.glb -q
  EXIT 0 REMOVE ${FAULTS}/link-alias.glb PRESENT ${FAULTS}/link-alias.glb)

# --- what the input holds, shown at a readable length and with its control bytes escaped --------------
string(REPEAT "!" 2000000 fault_bang)
string(REPLACE "@IMAGES@" "" long_gltf "${fault_point}")
string(REPLACE "@BUFFER@" "data:application/octet-stream;base64,${fault_bang}" long_gltf "${long_gltf}")
file(WRITE ${FAULTS}/data-uri-2mb.gltf "${long_gltf}")
string(REPEAT "!" 300 fault_bang)
hyperskin_cli_test(fault_data_uri_2mb_message
  ARGS compress ${FAULTS}/data-uri-2mb.gltf -o ${FAULTS}/data-uri.glb
  EXIT 2 STDERR "^Error: [^\n]*data-uri-2mb\\.gltf: [^\n]*data:application/octet-stream;base64,!!!!!!!!!![^\n]*\\.\\.\\. \\(2000037 bytes\\)"
  STDERR_NOT "${fault_bang}" ABSENT ${FAULTS}/data-uri.glb)
# ESC c resets a terminal; a bracket would split CMake's lists, so none is used.
string(ASCII 27 fault_escape)
string(REPLACE "@IMAGES@" "" control_gltf "${fault_point}")
string(REPLACE "@BUFFER@" "data:application/octet-stream;base64,AAAA\\u001bc\\u0007" control_gltf "${control_gltf}")
file(WRITE ${FAULTS}/control-uri.gltf "${control_gltf}")
hyperskin_cli_test(fault_uri_control_bytes_escaped
  ARGS compress ${FAULTS}/control-uri.gltf -o ${FAULTS}/control-uri.glb
  EXIT 2 STDERR "base64,AAAA\\\\x1Bc\\\\x07" STDERR_NOT "${fault_escape}" ABSENT ${FAULTS}/control-uri.glb)
# A path given on the command line reaches stderr escaped too.
hyperskin_cli_test(fault_path_control_bytes_escaped
  ARGS compress "${FAULTS}/no-such-${fault_escape}c.glb" -o ${FAULTS}/control-path.glb
  EXIT 2 STDERR "no-such-\\\\x1Bc\\.glb: no such file" STDERR_NOT "${fault_escape}")

# An output or report path that is one of the files the input reads (its buffer named .glb or .json) is refused,
# exit 1, and that file stays as it was. Run on a copy, so the test data cannot be harmed.
set(SELF_NAMED ${OUT}/self_named)
hyperskin_cli_test(fault.self_named_copy
  COMMAND ${CMAKE_COMMAND} -E copy_directory ${DATA}/self_named ${SELF_NAMED} EXIT 0
  SETUP fault.self_named_copy)
hyperskin_cli_test(fault.report_over_input_buffer
  ARGS compress ${SELF_NAMED}/wave-json-buffer.gltf -o ${SELF_NAMED}/out-json.glb -r ${SELF_NAMED}/wave-geometry.json -q
  EXIT 1 STDERR "^Error: --report [^\n]*wave-geometry\\.json: is [^\n]*, which the input reads"
  ABSENT ${SELF_NAMED}/out-json.glb REQUIRES fault.self_named_copy SETUP fault.report_over_input_buffer)
hyperskin_cli_test(fault.output_over_input_buffer
  ARGS compress ${SELF_NAMED}/wave-glb-buffer.gltf -o ${SELF_NAMED}/wave-geometry.glb -q
  EXIT 1 STDERR "^Error: -o [^\n]*wave-geometry\\.glb: is [^\n]*, which the input reads"
  REQUIRES fault.self_named_copy SETUP fault.output_over_input_buffer)
foreach(name json glb)
  hyperskin_cli_test(fault.input_buffer_intact_${name}
    COMMAND ${CMAKE_COMMAND} -E compare_files ${DATA}/self_named/wave-geometry.${name} ${SELF_NAMED}/wave-geometry.${name}
    EXIT 0 REQUIRES "fault.report_over_input_buffer;fault.output_over_input_buffer")
endforeach()

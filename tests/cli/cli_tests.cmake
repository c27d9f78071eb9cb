# hyperskin tests: the command-line tool on samples/ and tests/data/ (included by tests/CMakeLists.txt after
# support/cli_test.cmake, whose hyperskin_cli_test() and variables it uses). Whole-sample runs carry the label
# `slow`; the validator checks (label `validator`) are added when node and node_modules/gltf-validator
# (`npm ci`) are present.

# --- usage: exit 1 -----------------------------------------------------------------------------
hyperskin_cli_test(version ARGS --version EXIT 0 STDOUT "^0\\.1\\.0")
hyperskin_cli_test(help ARGS --help EXIT 0
  STDOUT "compress" "report" "help COMMAND" "Exit codes: 0 ok, 1 usage error, 2 input" STDOUT_NOT "[^\n]{101}")
foreach(form "help;compress" "compress;--help")
  string(REPLACE ";" "_" name "${form}")
  string(REPLACE "-" "" name "${name}")
  hyperskin_cli_test(${name} ARGS ${form} EXIT 0
    STDOUT "--bones N=16" "--influences" "--weight-bits 8\\|16=8" "--iterations N=300" "--threads N=0" "--report"
           "--quiet" "--rest" "-o,--output" "--no-quantize-mesh" "--compress none\\|meshopt\\|draco=none\n" "Examples:"
           "Exit codes: 0 ok, 1 usage error, 2 input"
    STDOUT_NOT "[^\n]{101}" "\\{none,meshopt,draco\\}" "\\{false\\}" "--json")
endforeach()
hyperskin_cli_test(help_report ARGS help report EXIT 0 STDOUT "--json" "--match-vertices" "Examples:"
  STDOUT_NOT "[^\n]{101}" "--bones" "INPUT is a")
hyperskin_cli_test(no_arguments EXIT 1 STDERR "Usage: hyperskin compress" "hyperskin report")
hyperskin_cli_test(unknown_flag ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/unknown.glb --frobnicate
  EXIT 1 STDERR "^Error: .*--frobnicate" REMOVE ${OUT}/unknown.glb ABSENT ${OUT}/unknown.glb)
hyperskin_cli_test(unknown_command ARGS squash ${SAMPLES}/tentacle.glb EXIT 1 STDERR "^Error: .*squash")
hyperskin_cli_test(bones_zero ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/b0.glb --bones 0
  EXIT 1 STDERR "^Error: --bones: '0' is out of range \\(accepted: 1 \\.\\. 65535\\)" ABSENT ${OUT}/b0.glb)
hyperskin_cli_test(bones_not_a_number ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/babc.glb --bones abc
  EXIT 1 STDERR "^Error: --bones: 'abc' is not an integer" ABSENT ${OUT}/babc.glb)
# A build without Draco or meshoptimizer refuses their --compress value as a usage error (exit 1).
foreach(codec draco meshopt)
  string(TOUPPER ${codec} upper)
  if(NOT HYPERSKIN_WITH_${upper})
    hyperskin_cli_test(compress_${codec}_not_built
      ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/no-${codec}.glb --compress ${codec}
      EXIT 1 STDERR "^Error: --compress ${codec}: this hyperskin was built without" ABSENT ${OUT}/no-${codec}.glb)
  endif()
endforeach()
hyperskin_cli_test(influences_above_bones
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/k9.glb --bones 4 --influences 9
  EXIT 1 STDERR "^Error: --influences 9 exceeds --bones 4" ABSENT ${OUT}/k9.glb)
# Fewer bones than the default 4 influences: K follows B (only an explicit --influences above B is an error).
hyperskin_cli_test(influences_default_follows_bones
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/b2.glb --bones 2 --report ${OUT}/b2.json --quiet
  EXIT 0 REMOVE ${OUT}/b2.glb ${OUT}/b2.json PRESENT ${OUT}/b2.glb JSON ${OUT}/b2.json bones EQUAL 2 influences EQUAL 2)
# Report paths that would replace a file the run reads or writes: usage errors before any work, nothing written.
hyperskin_cli_test(report_path_is_input
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rin.glb --report ${SAMPLES}/tentacle.glb
  EXIT 1 STDERR "^Error: --report .*tentacle.glb: is also .*tentacle.glb \\(the report would replace it\\)"
  REMOVE ${OUT}/rin.glb ABSENT ${OUT}/rin.glb)
hyperskin_cli_test(report_path_is_output
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rout.glb --report ${OUT}/rout.glb
  EXIT 1 STDERR "^Error: --report .*rout.glb: is also" REMOVE ${OUT}/rout.glb ABSENT ${OUT}/rout.glb)
# A report that cannot be written is found before the solve, like an output folder that is missing (exit 4).
hyperskin_cli_test(report_path_missing_folder
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rmiss.glb --report ${OUT}/no-such-folder/r.json
  EXIT 4 STDERR "^Error: [^\n]*r\\.json: folder .* does not exist" REMOVE ${OUT}/rmiss.glb ABSENT ${OUT}/rmiss.glb)
hyperskin_cli_test(report_path_is_folder
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rdir.glb --report ${OUT}
  EXIT 4 STDERR "^Error: [^\n]*: is a folder, expected a file name" REMOVE ${OUT}/rdir.glb ABSENT ${OUT}/rdir.glb)
hyperskin_cli_test(report_json_is_reference
  ARGS report ${SAMPLES}/tentacle.glb ${SAMPLES}/tentacle.glb --json ${SAMPLES}/tentacle.glb
  EXIT 1 STDERR "^Error: --json .*: is also")
hyperskin_cli_test(rms_error_nan ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/enan.glb --rms-error nan
  EXIT 1 STDERR "^Error: --rms-error: 'nan' is not a number \\(accepted: 1e-9 \\.\\. 1\\)" ABSENT ${OUT}/enan.glb)
hyperskin_cli_test(rms_error_too_small ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/esmall.glb --rms-error 1e-10
  EXIT 1 STDERR "^Error: --rms-error: '1e-10' is out of range \\(accepted: 1e-9 \\.\\. 1\\)" ABSENT ${OUT}/esmall.glb)
hyperskin_cli_test(rest_not_a_file
  ARGS compress ${DATA}/inputs/static_obj -o ${OUT}/restdev.glb --rest /dev/zero
  EXIT 2 STDERR "^Error: /dev/zero: not a regular file" ABSENT ${OUT}/restdev.glb)
hyperskin_cli_test(influences_zero ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/k0.glb --influences 0
  EXIT 1 STDERR "^Error: --influences: '0' is out of range")
hyperskin_cli_test(weight_bits_12 ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/w12.glb --weight-bits 12
  EXIT 1 STDERR "^Error: --weight-bits" ABSENT ${OUT}/w12.glb)
hyperskin_cli_test(position_bits_7 ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/p7.glb --quantize-mesh --position-bits 7
  EXIT 1 STDERR "^Error: --position-bits" ABSENT ${OUT}/p7.glb)
hyperskin_cli_test(position_bits_without_quantization
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/p12.glb --position-bits 12 --no-quantize-mesh
  EXIT 1 STDERR "^Error: --position-bits 12: positions are quantized only with --quantize-mesh, --compress draco or"
  REMOVE ${OUT}/p12.glb ABSENT ${OUT}/p12.glb)
hyperskin_cli_test(keep_vertex_order_without_meshopt
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/kept.glb --keep-vertex-order --compress draco
  EXIT 1 STDERR "^Error: --keep-vertex-order: only --compress meshopt" ABSENT ${OUT}/kept.glb)
hyperskin_cli_test(short_rotations_without_meshopt
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/short.glb --short-rotations --quantize-mesh
  EXIT 1 STDERR "^Error: --short-rotations: only --compress meshopt" ABSENT ${OUT}/short.glb)
hyperskin_cli_test(threads_negative ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/tneg.glb --threads -1
  EXIT 1 STDERR "^Error: --threads")
hyperskin_cli_test(output_txt ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/out.txt
  EXIT 1 STDERR "^Error: -o .*out\\.txt: the output must end in \\.glb or \\.gltf" REMOVE ${OUT}/out.txt
  ABSENT ${OUT}/out.txt)
hyperskin_cli_test(output_missing ARGS compress ${SAMPLES}/tentacle.glb EXIT 1 STDERR "^Error: .*--output")
hyperskin_cli_test(rest_with_glb_input
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rest.glb --rest ${SAMPLES}/tentacle-rest.obj
  EXIT 1 STDERR "^Error: --rest .*folder of OBJ" ABSENT ${OUT}/rest.glb)
hyperskin_cli_test(report_one_file ARGS report ${SAMPLES}/tentacle.glb EXIT 1 STDERR "^Error: .*CANDIDATE")

# --- unreadable or invalid input: exit 2, a message naming the file, no output ------------------
hyperskin_cli_test(missing_input ARGS compress ${OUT}/no-such-file.glb -o ${OUT}/missing.glb
  EXIT 2 STDERR "^Error: [^\n]*no-such-file\\.glb: " REMOVE ${OUT}/missing.glb ABSENT ${OUT}/missing.glb)
hyperskin_cli_test(missing_rest
  ARGS compress ${SAMPLES}/tentacle-obj -o ${OUT}/missing-rest.glb --rest ${OUT}/no-such-rest.obj
  EXIT 2 STDERR "^Error: [^\n]*no-such-rest\\.obj: " ABSENT ${OUT}/missing-rest.glb)
hyperskin_cli_test(truncated_glb ARGS compress ${OUT}/truncated.glb -o ${OUT}/truncated-out.glb
  TRUNCATE ${SAMPLES}/tentacle.glb ${OUT}/truncated.glb 40000
  EXIT 2 STDERR "^Error: [^\n]*truncated\\.glb: " REMOVE ${OUT}/truncated-out.glb ABSENT ${OUT}/truncated-out.glb)
hyperskin_cli_test(truncated_header ARGS compress ${OUT}/header.glb -o ${OUT}/header-out.glb
  TRUNCATE ${SAMPLES}/tentacle.glb ${OUT}/header.glb 10
  EXIT 2 STDERR "^Error: [^\n]*header\\.glb: " ABSENT ${OUT}/header-out.glb)
hyperskin_cli_test(report_missing_candidate ARGS report ${SAMPLES}/tentacle.glb ${OUT}/no-such-candidate.glb
  EXIT 2 STDERR "^Error: [^\n]*no-such-candidate\\.glb: ")
hyperskin_cli_test(report_different_meshes
  ARGS report ${SAMPLES}/tentacle.glb ${DATA}/groundtruth/cylinder-poses-1.glb
  EXIT 2 STDERR "^Error: [^\n]*: candidate has 420 vertices, expected 290")
file(GLOB bad_inputs LIST_DIRECTORIES false ${DATA}/bad/*)
foreach(bad ${bad_inputs})
  get_filename_component(bad_name ${bad} NAME)
  if(NOT bad_name MATCHES "\\.(glb|gltf)$")  # notes, generator scripts, external buffers
    continue()
  endif()
  string(REGEX REPLACE "[^A-Za-z0-9_.-]" "_" test_name "${bad_name}")
  string(REPLACE "." "\\." bad_re "${bad_name}")
  hyperskin_cli_test(bad.${test_name} ARGS compress ${bad} -o ${OUT}/bad-${test_name}.glb
    EXIT 2 STDERR "^Error: [^\n]*${bad_re}" STDERR_NOT "terminate called|Segmentation|Aborted"
    REMOVE ${OUT}/bad-${test_name}.glb ABSENT ${OUT}/bad-${test_name}.glb)
endforeach()

# --- report: any two animated files with the same vertices ------------------------------------
hyperskin_cli_test(report_self ARGS report ${SAMPLES}/tentacle.glb ${SAMPLES}/tentacle.glb --json ${OUT}/self.json
  EXIT 0 STDOUT "\ne_rms +0 " "\nmax error +0 " "\nframes +40\n" "\nvertices +290\n"
  REMOVE ${OUT}/self.json
  JSON ${OUT}/self.json e_rms EQUAL 0 rms EQUAL 0 max_error EQUAL 0 kg_error EQUAL 0 vertices EQUAL 290
       frames EQUAL 40 bones EQUAL 0)
hyperskin_cli_test(report_self_json_stdout ARGS report ${SAMPLES}/tentacle.glb ${SAMPLES}/tentacle.glb --json -
  EXIT 0 STDOUT "^{\n *\"version\"" "\"e_rms\": 0")
foreach(sample AnimatedMorphCube/AnimatedMorphCube.gltf MorphStressTest/MorphStressTest.gltf
               SimpleSkin/SimpleSkin.gltf Fox/Fox.glb)
  get_filename_component(stem ${sample} NAME_WE)
  if(EXISTS ${DATA}/gltf-samples/${sample})
    hyperskin_cli_test(report_self.${stem} ARGS report ${DATA}/gltf-samples/${sample} ${DATA}/gltf-samples/${sample}
      EXIT 0 STDOUT "\ne_rms +0 ")
  endif()
endforeach()

# --- compress: the sample, each output format, an OBJ folder; each output must validate ----------
set(validated "")
# hyperskin_compress_test(NAME INPUT OUTPUT E_RMS_BELOW [flags...]): exit 0, report on stdout and in JSON, the
# error below a bound about 3x what the solver reaches (a guard against a loss of quality).
macro(hyperskin_compress_test name input output e_rms_below)
  hyperskin_cli_test(compress.${name} ARGS compress ${input} -o ${output} --report ${output}.json ${ARGN}
    EXIT 0 STDOUT "\ne_rms +[0-9]" "\nbpvf file +[0-9]" STDERR_NOT "Error"
    REMOVE ${output} ${output}.json PRESENT ${output} ${output}.json
    JSON ${output}.json e_rms LESS ${e_rms_below} bpvf_file GREATER 0 output_bytes GREATER 0 frames GREATER 0
    SETUP compressed.${name} LABELS slow TIMEOUT 300)
  list(APPEND validated ${name} ${output})
endmacro()

# The solver reaches (e_rms) about 0.16, 2.2, 1.3, 0.21 (ground truth: 4 bones) and 2e-5.
hyperskin_compress_test(tentacle ${SAMPLES}/tentacle.glb ${OUT}/tentacle.glb 0.5)
hyperskin_compress_test(tentacle_gltf_16bit ${SAMPLES}/tentacle.glb ${OUT}/tentacle.gltf 6
  --bones 8 --influences 2 --weight-bits 16 --threads 1)
hyperskin_compress_test(tentacle_obj ${SAMPLES}/tentacle-obj ${OUT}/tentacle-obj.glb 4
  --rest ${SAMPLES}/tentacle-rest.obj --bones 6)
hyperskin_compress_test(cylinder ${DATA}/groundtruth/cylinder-poses-1.glb ${OUT}/cylinder.glb 0.6 --bones 4)
hyperskin_compress_test(morph_cube ${DATA}/gltf-samples/AnimatedMorphCube/AnimatedMorphCube.gltf
  ${OUT}/morph-cube.glb 0.01 --bones 4 --always-skin --quiet)
# Its NORMAL targets: the stored NORMAL fitted to the skin (fitRestNormals) keeps the normals about 3.7 / 7.5 / 28
# degrees mean / worst key's mean / largest from the input's (storing the input's NORMAL would give about 5.0 / - / 48);
# one normal target (--normal-tolerance 2) brings them to about 1.3 / 1.7 / 10, within its bounds of 2 and 30.
hyperskin_cli_test(compress.morph_cube_normals
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/morph-cube.glb.json normal_frame_mean_degrees LESS 2 normal_max_degrees LESS 30 normal_targets EQUAL 1
  REQUIRES compressed.morph_cube)
# More than 4 influences: a second JOINTS/WEIGHTS set, read as its own accessor (reading the sets as if they were
# interleaved per vertex gives an e_rms of hundreds). The solver reaches about 0.84.
hyperskin_compress_test(two_weight_sets ${DATA}/groundtruth/cylinder-poses-1.glb ${OUT}/two-sets.glb 2.5
  --bones 6 --influences 6 --quiet)

# Residual morph targets: what 4 bones miss of the tentacle as 3 morph targets under the skin (meshopt fixed point,
# quantized rest), about e_rms 1.0 (3.0 without them) at bpvf_targets 2.9. Its report of the file
# against the input gives the same numbers (the importer applies the targets before the skin).
hyperskin_compress_test(residual_targets ${SAMPLES}/tentacle.glb ${OUT}/residual-targets.glb 1.5
  --bones 4 --residual-targets 3 --compress meshopt --quantize-mesh --keep-vertex-order --quiet)
hyperskin_cli_test(compress.residual_targets_counted
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/residual-targets.glb.json residual_targets GREATER 2 residual_targets LESS 5 bpvf_targets GREATER 0
  REQUIRES compressed.residual_targets)
hyperskin_cli_test(report_reproduces_residual_targets
  ARGS report ${SAMPLES}/tentacle.glb ${OUT}/residual-targets.glb --json ${OUT}/residual-targets-report.json
  EXIT 0 REMOVE ${OUT}/residual-targets-report.json
  JSON_SAME ${OUT}/residual-targets.glb.json ${OUT}/residual-targets-report.json e_rms rms max_error vertices frames
  REQUIRES compressed.residual_targets LABELS slow)
hyperskin_cli_test(usage.residual_targets_range
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/targets-65.glb --residual-targets 65
  EXIT 1 STDERR "residual-targets" ABSENT ${OUT}/targets-65.glb)
hyperskin_cli_test(usage.residual_targets_draco
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/targets-draco.glb --residual-targets 2 --compress draco
  EXIT 1 STDERR "^Error: --residual-targets: not with --compress draco" ABSENT ${OUT}/targets-draco.glb)

# Key corrections (--max-error): at every key, each vertex farther than 0.2 % of D from the input gets a
# correction in one sparse morph target per key, so the file's largest error at the keys is 0.2 % of D, up to the
# grid's rounding and the joints' fixed point (6 bones: a few targets and vertex-keys; 4 bones: one target per key,
# thousands of vertex-keys). The validator checks the file (sparse accessors over zeros, their views
# meshopt-compressed). The input's vertex order, for the report of the file alone.
hyperskin_compress_test(key_corrections ${SAMPLES}/tentacle.glb ${OUT}/key-corrections.glb 2
  --bones 6 --max-error 0.002 --compress meshopt --quantize-mesh --position-bits 12 --keep-vertex-order --always-skin
  --quiet)
hyperskin_cli_test(compress.key_corrections_bound
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/key-corrections.glb.json max_error_relative LESS 0.00201 correction_targets GREATER 5
       corrected_vertices GREATER 5 bpvf_targets GREATER 0
  REQUIRES compressed.key_corrections LABELS long)
hyperskin_cli_test(report_reproduces_key_corrections
  ARGS report ${SAMPLES}/tentacle.glb ${OUT}/key-corrections.glb --json ${OUT}/key-corrections-report.json
  EXIT 0 REMOVE ${OUT}/key-corrections-report.json
  JSON_SAME ${OUT}/key-corrections.glb.json ${OUT}/key-corrections-report.json e_rms rms max_error vertices frames
  REQUIRES compressed.key_corrections LABELS slow)
# With 3 bones some vertices collapse at a key and not at the next: no correction through those bones reaches them
# without a spike midway, so they fall back to one more joint at the identity, where the corrections place them
# exactly, to 0.2 % of D up to the grid's rounding. Validated; the same bytes at 1 and 2 threads.
foreach(threads 1 2)
  hyperskin_compress_test(key_corrections_fallback_${threads} ${SAMPLES}/tentacle.glb
    ${OUT}/key-corrections-fallback-${threads}.glb 2 --bones 3 --max-error 0.002 --compress meshopt
    --quantize-mesh --position-bits 12 --key-tolerance 0 --threads ${threads} --always-skin --quiet)
endforeach()
hyperskin_cli_test(compress.key_corrections_fallback
  COMMAND ${CMAKE_COMMAND} -E compare_files ${OUT}/key-corrections-fallback-1.glb ${OUT}/key-corrections-fallback-2.glb
  EXIT 0
  JSON ${OUT}/key-corrections-fallback-1.glb.json fallback_vertices GREATER 0 max_error_relative LESS 0.00201
  REQUIRES "compressed.key_corrections_fallback_1;compressed.key_corrections_fallback_2")
hyperskin_cli_test(usage.max_error_range
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/corrections-range.glb --max-error 2
  EXIT 1 STDERR "--max-error" ABSENT ${OUT}/corrections-range.glb)
# The flag of the bound's old name is refused with the new one, never read with another meaning.
hyperskin_cli_test(usage.max_vertex_error_renamed
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/corrections-renamed.glb --max-vertex-error 0.001
  EXIT 1 STDERR "^Error: [^\n]*--max-vertex-error[^\n]*renamed to --max-error[^\n]*--rms-error"
  ABSENT ${OUT}/corrections-renamed.glb)
hyperskin_cli_test(usage.max_error_draco
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/corrections-draco.glb --max-error 0.001 --compress draco
  EXIT 1 STDERR "^Error: --max-error: not with --compress draco" ABSENT ${OUT}/corrections-draco.glb)

# Same input and settings give the same bytes with 1 or 2 threads.
foreach(threads 1 2)
  hyperskin_cli_test(compress.threads_${threads}
    ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/threads-${threads}.glb --bones 6 --threads ${threads} --quiet
    EXIT 0 REMOVE ${OUT}/threads-${threads}.glb PRESENT ${OUT}/threads-${threads}.glb
    SETUP threads_${threads} LABELS slow)
endforeach()
hyperskin_cli_test(deterministic_across_threads
  COMMAND ${CMAKE_COMMAND} -E compare_files ${OUT}/threads-1.glb ${OUT}/threads-2.glb
  EXIT 0 REQUIRES "threads_1;threads_2" LABELS slow)

# The report of the written file against its input reproduces the numbers compress printed.
hyperskin_cli_test(report_reproduces_compress
  ARGS report ${SAMPLES}/tentacle.glb ${OUT}/tentacle.glb --json ${OUT}/tentacle-report.json
  EXIT 0 STDOUT "\ne_rms +[0-9]" REMOVE ${OUT}/tentacle-report.json
  JSON_SAME ${OUT}/tentacle.glb.json ${OUT}/tentacle-report.json e_rms rms max_error kg_error vertices frames
  REQUIRES compressed.tentacle LABELS slow)
hyperskin_cli_test(quiet ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/quiet.glb --bones 4 --quiet
  EXIT 0 STDOUT "\ne_rms " STDERR_NOT "." REMOVE ${OUT}/quiet.glb PRESENT ${OUT}/quiet.glb LABELS slow)
hyperskin_cli_test(progress ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/progress.glb --bones 4
  EXIT 0 STDERR "import:" "solve: " "rms" "export:" REMOVE ${OUT}/progress.glb LABELS slow)
hyperskin_cli_test(bones_above_vertices
  ARGS compress ${DATA}/gltf-samples/SimpleMorph/SimpleMorph.gltf -o ${OUT}/many-bones.glb --bones 500 --influences 4
       --always-skin --report ${OUT}/many-bones.json
  EXIT 0 STDERR "Warning: .*--bones 500 exceeds its 3 vertices; using 3 bones" REMOVE ${OUT}/many-bones.glb
  JSON ${OUT}/many-bones.json bones EQUAL 3 influences EQUAL 3)
hyperskin_cli_test(output_folder_missing ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/no/such/folder/x.glb
  EXIT 4 STDERR "^Error: [^\n]*x\\.glb: folder" ABSENT ${OUT}/no/such/folder/x.glb)
# An output name near the 255-byte limit (250 here): the temporary file beside it has a short name of its own.
string(REPEAT "n" 246 long_name)
hyperskin_cli_test(output_name_250_bytes
  ARGS compress ${DATA}/gltf-samples/SimpleMorph/SimpleMorph.gltf -o ${OUT}/${long_name}.glb --quiet
  EXIT 0 REMOVE ${OUT}/${long_name}.glb PRESENT ${OUT}/${long_name}.glb)
hyperskin_cli_test(report_json_unwritable
  ARGS report ${SAMPLES}/tentacle.glb ${SAMPLES}/tentacle.glb --json ${OUT}/no/such/folder/r.json
  EXIT 4 STDERR "^Error: [^\n]*r\\.json: ")

# --- output options: --compress, --quantize-mesh, --transforms, each combination as .glb and .gltf ---
# Each output reads back (compress re-imports it for the report), carries its geometry byte count, and is
# validated below. The solver reaches (e_rms, 16 bones) about 0.25 affine, 1.35 rigid, with or without
# compression and quantization (quantized positions and meshopt rotations add below 0.001).
foreach(transforms affine rigid)
  foreach(compress none meshopt draco)
    if((compress STREQUAL "meshopt" AND NOT HYPERSKIN_WITH_MESHOPT) OR (compress STREQUAL "draco" AND NOT HYPERSKIN_WITH_DRACO))
      continue()
    endif()
    foreach(quantize OFF ON)
      foreach(extension glb gltf)
        set(name options_${transforms}_${compress})
        set(flags --compress ${compress} --transforms ${transforms} --quiet)
        if(quantize)
          string(APPEND name _quantized)
          list(APPEND flags --quantize-mesh)
        endif()
        string(APPEND name _${extension})
        if(transforms STREQUAL "rigid")
          set(bound 4)
        else()
          set(bound 0.8)
        endif()
        set(output ${OUT}/${name}.${extension})
        hyperskin_cli_test(compress.${name} ARGS compress ${SAMPLES}/tentacle.glb -o ${output} --report ${output}.json ${flags}
          EXIT 0 STDOUT "\ne_rms +[0-9]" "\nbpvf geometry +[0-9]" "\ngeometry data +[0-9]+ +bytes"
          REMOVE ${output} ${output}.json PRESENT ${output} ${output}.json
          JSON ${output}.json e_rms LESS ${bound} geometry_bytes GREATER 0 bpvf_geometry GREATER 0
               animation_bytes GREATER 0 skin_bytes GREATER 0 inverse_bind_bytes GREATER 0 output_bytes GREATER 0
          SETUP compressed.${name} LABELS slow TIMEOUT 300)
        list(APPEND validated ${name} ${output})
      endforeach()
    endforeach()
  endforeach()
endforeach()

# Compressed and quantized output is byte-identical with 1 or 2 threads.
set(compressions "")
if(HYPERSKIN_WITH_MESHOPT)
  list(APPEND compressions meshopt)
endif()
if(HYPERSKIN_WITH_DRACO)
  list(APPEND compressions draco)
endif()
foreach(compress ${compressions})
  foreach(threads 1 2)
    hyperskin_cli_test(compress.${compress}_threads_${threads}
      ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/${compress}-threads-${threads}.glb --bones 6 --threads ${threads}
           --compress ${compress} --quantize-mesh --quiet
      EXIT 0 REMOVE ${OUT}/${compress}-threads-${threads}.glb PRESENT ${OUT}/${compress}-threads-${threads}.glb
      SETUP ${compress}_threads_${threads} LABELS slow)
  endforeach()
  hyperskin_cli_test(deterministic_across_threads_${compress}
    COMMAND ${CMAKE_COMMAND} -E compare_files ${OUT}/${compress}-threads-1.glb ${OUT}/${compress}-threads-2.glb
    EXIT 0 REQUIRES "${compress}_threads_1;${compress}_threads_2" LABELS slow)
endforeach()

# `report` of a compressed output against its input reproduces what compress printed.
set(reproduced "")
if(HYPERSKIN_WITH_MESHOPT)
  list(APPEND reproduced options_affine_meshopt_quantized_glb)
endif()
if(HYPERSKIN_WITH_DRACO)
  list(APPEND reproduced options_rigid_draco_quantized_gltf)
endif()
# --compress meshopt puts the vertices in the order the triangles use them, so `report` pairs them by
# position (--match-vertices) and, without that flag, warns that they look reordered.
foreach(name ${reproduced})
  string(REGEX REPLACE "^.*_(glb|gltf)$" "${name}.\\1" file ${name})
  set(match "")
  if(name MATCHES "meshopt")
    set(match --match-vertices)
  endif()
  hyperskin_cli_test(report_reproduces_compress.${name}
    ARGS report ${SAMPLES}/tentacle.glb ${OUT}/${file} --json ${OUT}/${name}-report.json ${match}
    EXIT 0 STDOUT "\ne_rms +[0-9]" REMOVE ${OUT}/${name}-report.json
    JSON_SAME ${OUT}/${file}.json ${OUT}/${name}-report.json e_rms rms max_error kg_error vertices frames
    REQUIRES compressed.${name} LABELS slow)
endforeach()
if(HYPERSKIN_WITH_MESHOPT)
  hyperskin_cli_test(report_reordered_vertices_warns
    ARGS report ${SAMPLES}/tentacle.glb ${OUT}/options_affine_meshopt_quantized_glb.glb
    EXIT 0 STDERR "look reordered|use --match-vertices" REQUIRES compressed.options_affine_meshopt_quantized_glb
    LABELS slow)
  # --keep-vertex-order: the input's order, compared by index as compress itself does.
  hyperskin_cli_test(compress.keep_vertex_order
    ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/kept-order.glb --bones 6 --compress meshopt --quantize-mesh
         --keep-vertex-order --report ${OUT}/kept-order.json --quiet
    EXIT 0 REMOVE ${OUT}/kept-order.glb PRESENT ${OUT}/kept-order.glb SETUP kept_order LABELS slow)
  # --short-rotations: 16-bit QUATERNION-filter rotations; validated below.
  hyperskin_cli_test(compress.short_rotations
    ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/short-rotations.glb --bones 6 --compress meshopt --short-rotations
         --report ${OUT}/short-rotations.json --quiet
    EXIT 0 REMOVE ${OUT}/short-rotations.glb PRESENT ${OUT}/short-rotations.glb
    JSON ${OUT}/short-rotations.json rms_relative LESS 0.01 animation_bytes GREATER 0
    SETUP compressed.short_rotations LABELS slow)
  list(APPEND validated short_rotations ${OUT}/short-rotations.glb)
  hyperskin_cli_test(report_kept_vertex_order
    ARGS report ${SAMPLES}/tentacle.glb ${OUT}/kept-order.glb --json ${OUT}/kept-order-report.json
    EXIT 0 STDERR_NOT "match-vertices" REMOVE ${OUT}/kept-order-report.json
    JSON_SAME ${OUT}/kept-order.json ${OUT}/kept-order-report.json e_rms rms max_error kg_error
    REQUIRES kept_order LABELS slow)
endif()
hyperskin_cli_test(compressed_output_folder_missing
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/no/such/folder/c.glb --compress meshopt --quantize-mesh
  EXIT 4 STDERR "^Error: [^\n]*c\\.glb: folder" ABSENT ${OUT}/no/such/folder/c.glb)

# --- Khronos glTF validator on every output (needs `npm ci`) ------------------------------------
if(HYPERSKIN_VALIDATE)
  while(validated)
    list(POP_FRONT validated name output)
    hyperskin_cli_test(validate.${name} COMMAND ${HYPERSKIN_VALIDATE} ${output}
      EXIT 0 STDOUT ": 0 errors" REQUIRES compressed.${name} LABELS "slow;validator")
  endwhile()
endif()

# --- hyperskin-bench smoke test: a folder with one small ground-truth file, one row --------------
if(TARGET hyperskin_bench)
  file(MAKE_DIRECTORY ${OUT}/bench)
  hyperskin_cli_test(bench_copy
    COMMAND ${CMAKE_COMMAND} -E copy ${DATA}/groundtruth/cylinder-poses-1.glb ${OUT}/bench/cylinder-poses-1.glb
    EXIT 0 SETUP bench_folder LABELS bench)
  hyperskin_cli_test(bench_smoke
    COMMAND $<TARGET_FILE:hyperskin_bench> ${OUT}/bench --bones 4
    EXIT 0 STDOUT "^file\tvertices\t" "\ncylinder-poses-1\\.glb\t420\t4\t4\t4\t[0-9]" REQUIRES bench_folder
    TIMEOUT 20 LABELS bench)
  # --ground-truth: only SET-poses-N files with SET.gtw.bin and SET-poses-N.gtt.bin beside them; the
  # cylinder set is reproduced to round-off (about 1.7e-7 D: the row must show e-07 or smaller).
  file(MAKE_DIRECTORY ${OUT}/bench-gt)
  hyperskin_cli_test(bench_gt_copy
    COMMAND ${CMAKE_COMMAND} -E copy ${DATA}/groundtruth/cylinder-poses-1.glb ${DATA}/groundtruth/cylinder.gtw.bin
            ${DATA}/groundtruth/cylinder-poses-1.gtt.bin ${DATA}/inputs/static_only.gltf ${OUT}/bench-gt
    EXIT 0 SETUP bench_gt_folder LABELS bench)
  hyperskin_cli_test(bench_ground_truth
    COMMAND $<TARGET_FILE:hyperskin_bench> ${OUT}/bench-gt --ground-truth
    EXIT 0 STDOUT "^file\tvertices\tframes\tbones\tmax_error_relative\ttruth_max_error_relative\t"
                  "\ncylinder-poses-1\\.glb\t420\t4\t4\t[0-9.]+e-(0[7-9]|[1-9][0-9])\t"
    STDOUT_NOT "static_only" REQUIRES bench_gt_folder TIMEOUT 30 LABELS bench)
  # Weights of another set (1538 vertices) beside a 420-vertex file: an ERROR row naming the file, exit 2.
  file(MAKE_DIRECTORY ${OUT}/bench-gt-bad)
  hyperskin_cli_test(bench_gt_bad_copy
    COMMAND ${CMAKE_COMMAND} -E copy ${DATA}/groundtruth/cylinder-poses-1.glb ${DATA}/groundtruth/cylinder-poses-1.gtt.bin
            ${OUT}/bench-gt-bad
    EXIT 0 SETUP bench_gt_bad_folder LABELS bench)
  hyperskin_cli_test(bench_gt_bad_weights_copy
    COMMAND ${CMAKE_COMMAND} -E copy ${DATA}/groundtruth/cube.gtw.bin ${OUT}/bench-gt-bad/cylinder.gtw.bin
    EXIT 0 SETUP bench_gt_bad_weights REQUIRES bench_gt_bad_folder LABELS bench)
  hyperskin_cli_test(bench_ground_truth_bad_sizes
    COMMAND $<TARGET_FILE:hyperskin_bench> ${OUT}/bench-gt-bad --ground-truth
    EXIT 2 STDOUT "\ncylinder-poses-1\\.glb\tERROR: ground truth: .*cylinder\\.gtw\\.bin: 6152 floats, expected a multiple of 420"
    REQUIRES bench_gt_bad_weights TIMEOUT 30 LABELS bench)

  # A file whose animation moves no mesh is a "skipped" row, not a failure (compress writes it through).
  file(MAKE_DIRECTORY ${OUT}/bench-static)
  hyperskin_cli_test(bench_static_copy
    COMMAND ${CMAKE_COMMAND} -E copy ${DATA}/inputs/static_only.gltf ${OUT}/bench-static/static_only.gltf
    EXIT 0 SETUP bench_static_folder LABELS bench)
  hyperskin_cli_test(bench_static_skipped
    COMMAND $<TARGET_FILE:hyperskin_bench> ${OUT}/bench-static --bones 4
    EXIT 0 STDOUT "\nstatic_only\\.gltf\tskipped: no animation moves a mesh" STDOUT_NOT "ERROR"
    REQUIRES bench_static_folder TIMEOUT 20 LABELS bench)
endif()

# --- what the command line must not replace or garble ------------------------------------------
# A report path that exists and is not a .json file may be a file the input reads: refused.
hyperskin_cli_test(report_replaces_only_json
  TRUNCATE ${SAMPLES}/tentacle-rest.obj ${OUT}/rest-copy.obj 200
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/report-obj.glb -r ${OUT}/rest-copy.obj --bones 2 -q
  EXIT 1 STDERR "^Error: --report [^\n]*rest-copy\\.obj: exists and is not a \\.json file" ABSENT ${OUT}/report-obj.glb)
# A report that cannot be written leaves the output as it was (here: there was none).
hyperskin_cli_test(report_unwritable_leaves_no_output
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/report-fails.glb -r /proc/self/r.json --bones 2 --iterations 5 -q
  EXIT 4 STDERR "r\\.json: cannot write the report" REMOVE ${OUT}/report-fails.glb ABSENT ${OUT}/report-fails.glb)
# Setting names become flags in messages, never inside a path.
hyperskin_cli_test(messages_keep_paths
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rest_obj/max_error.glb
  EXIT 4 STDERR "rest_obj/max_error\\.glb: folder" STDERR_NOT "--rest/|--max-error\\.glb")
hyperskin_cli_test(help_lists_commands ARGS help EXIT 0 STDOUT "Subcommands:" "compress" "report"
  STDOUT_NOT "Usage: hyperskin help")

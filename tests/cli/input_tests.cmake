# hyperskin tests: the command-line tool on every input kind (included by tests/CMakeLists.txt after
# support/cli_test.cmake, whose hyperskin_cli_test(), ${OUT}, ${DATA} and ${HYPERSKIN_VALIDATE} it uses). The inputs
# are in tests/data/inputs (made by make_inputs.py; README.md there) and tests/data/gltf-samples; each compress test
# checks the exit code, the report and its error bound (about 3x what the solver reaches), and the Khronos
# validator checks every input and output (label `validator`, when `npm ci` was run).
if(NOT COMMAND hyperskin_cli_test)
  return()
endif()

set(INPUTS ${DATA}/inputs)
set(input_validated "")  # pairs: test name, file
set(input_slow "")       # names of the tests labelled `slow` (their validator checks are slow too)

# hyperskin_input_test(NAME INPUT RMS_BELOW [flags...]): compress INPUT to ${OUT}/input-NAME.glb (or the
# OUTPUT_EXTENSION set before the call) with a JSON report; exit 0, rms_relative below the bound. These check that
# the solve reads each input kind right, so every animated mesh is solved and skinned (--reskin --always-skin);
# tests/cli/choice_tests.cmake checks what the plain command chooses.
macro(hyperskin_input_test name input rms_below)
  if(NOT DEFINED OUTPUT_EXTENSION)
    set(OUTPUT_EXTENSION glb)
  endif()
  set(output ${OUT}/input-${name}.${OUTPUT_EXTENSION})
  hyperskin_cli_test(input.${name} ARGS compress ${input} -o ${output} --report ${output}.json --reskin --always-skin
    ${ARGN}
    EXIT 0 STDOUT "\ne_rms +[0-9]" "\nmax error +[0-9]" STDERR_NOT "Error"
    REMOVE ${output} ${output}.json PRESENT ${output} ${output}.json
    JSON ${output}.json rms_relative LESS ${rms_below} rms GREATER 0 frames GREATER 0
    SETUP input.${name} ${HYPERSKIN_INPUT_TEST_EXTRA})
  list(APPEND input_validated ${name} ${output})
  if(HYPERSKIN_INPUT_TEST_EXTRA MATCHES "slow")
    list(APPEND input_slow ${name})
  endif()
  unset(OUTPUT_EXTENSION)
  unset(HYPERSKIN_INPUT_TEST_EXTRA)
endmacro()

# --- skinned input re-solved to fewer bones (level of detail) ------------------------------------
# skinned_chain.glb: 8 joints, two clips (9 and 5 keys). The solver reaches about RMS 0.29 %, max 1.1 % of D.
hyperskin_input_test(skinned_8_to_3_bones ${INPUTS}/skinned_chain.glb 0.01 --bones 3 --influences 3 --quiet)
hyperskin_cli_test(input.skinned_8_to_3_bones_report
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/input-skinned_8_to_3_bones.glb.json bones EQUAL 3 influences EQUAL 3 meshes EQUAL 1 frames EQUAL 14
       vertices EQUAL 120 max_error_relative LESS 0.03
  REQUIRES input.skinned_8_to_3_bones)
# `report` of the written file against the input reproduces what compress printed.
hyperskin_cli_test(input.skinned_8_to_3_bones_reproduced
  ARGS report ${INPUTS}/skinned_chain.glb ${OUT}/input-skinned_8_to_3_bones.glb
       --json ${OUT}/input-skinned_8_to_3_bones-report.json
  EXIT 0 STDOUT "\ne_rms +[0-9]" REMOVE ${OUT}/input-skinned_8_to_3_bones-report.json
  JSON_SAME ${OUT}/input-skinned_8_to_3_bones.glb.json ${OUT}/input-skinned_8_to_3_bones-report.json
            e_rms rms max_error vertices frames
  REQUIRES input.skinned_8_to_3_bones)
# The Khronos Fox (1728 vertices, 24 joints, clips Survey, Walk, Run) at 8 bones: about RMS 0.69 %, max 5.7 % of D.
if(EXISTS ${DATA}/gltf-samples/Fox/Fox.glb)
  set(HYPERSKIN_INPUT_TEST_EXTRA LABELS slow TIMEOUT 300)
  hyperskin_input_test(fox_24_to_8_bones ${DATA}/gltf-samples/Fox/Fox.glb 0.02 --bones 8 --quiet)
endif()

# --- one large motion between two keys (sparse_keys.glb: a bend ramped by keys 0 and 1 s) ----------------
# Interpolated joints follow another path than the morph blend between the two keys: 4.0 % of D midway with
# the input's keys only; compress adds midpoints as keys where the skin strays (src/fit/keys.cpp): about 3 keys
# added, 0.33 % of D between keys, RMS 0.011 % at the keys.
hyperskin_input_test(sparse_keys ${INPUTS}/sparse_keys.glb 0.001 --bones 4 --quiet)
hyperskin_cli_test(input.sparse_keys_between
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/input-sparse_keys.glb.json keys_added GREATER 1 max_error_between_keys_relative LESS 0.006 frames EQUAL 2
  REQUIRES input.sparse_keys)
# Its target also moves TEXCOORD_0, which a skin cannot carry: said on stderr (the output validates: its camera
# has no zfar, as in the input).
hyperskin_cli_test(input.sparse_keys_uv_target_warned
  ARGS compress ${INPUTS}/sparse_keys.glb -o ${OUT}/input-sparse_keys_uv.glb --bones 4
  EXIT 0 STDERR "also animate TEXCOORD_0; a skin moves only positions, normals and tangents"
  STDERR_NOT "TEXCOORD_0.*TEXCOORD_0"  # once, not once per key round
  REMOVE ${OUT}/input-sparse_keys_uv.glb PRESENT ${OUT}/input-sparse_keys_uv.glb)
# --rms-error is met by the solve; 8-bit rest positions then add more than the budget, and a warning says so.
hyperskin_cli_test(input.max_error_above_budget_in_file
  ARGS compress ${INPUTS}/sparse_keys.glb -o ${OUT}/input-rms-error-8bit.glb --rms-error 0.0005 --quantize-mesh
       --position-bits 8 --always-skin --report ${OUT}/input-rms-error-8bit.json
  EXIT 0 STDERR "Warning: [^\n]*the written file's RMS error is 0\\.001[0-9]* of the diagonal, above --rms-error 0\\.0005"
  REMOVE ${OUT}/input-rms-error-8bit.glb ${OUT}/input-rms-error-8bit.json
  JSON ${OUT}/input-rms-error-8bit.json rms_relative GREATER 0.0005)
# instanced.glb: node 'grove' draws the morph-target tube three times (EXT_mesh_gpu_instancing), node 'single' once.
# Engines do not instance a skinned mesh, so 'grove' stays as morph targets, said on stderr; 'single' is solved
# (InputKinds.InstancedNodeIsLeftAsMorphTargets checks the file).
hyperskin_cli_test(input.instanced_left_as_morph_targets
  ARGS compress ${INPUTS}/instanced.glb -o ${OUT}/input-instanced.glb --bones 3 --report ${OUT}/input-instanced.json
  EXIT 0 STDERR "Warning: [^\n]*node 'grove' [^\n]*EXT_mesh_gpu_instancing[^\n]*left as morph targets"
       "solve: node 'single'" STDERR_NOT "solve[^\n]*node 'grove'"
  REMOVE ${OUT}/input-instanced.glb ${OUT}/input-instanced.json
  JSON ${OUT}/input-instanced.json meshes EQUAL 2 max_error_relative LESS 1e-3)
list(APPEND input_validated instanced_left_as_morph_targets ${OUT}/input-instanced.glb)
# points_lines.glb: node 'cloud' draws points (three.js draws Points unskinned): left as morph targets, said on
# stderr; node 'tufted' (triangles and lines) is solved, both primitives (the lines with a warning).
hyperskin_cli_test(input.points_left_as_morph_targets
  ARGS compress ${INPUTS}/points_lines.glb -o ${OUT}/input-points_lines.glb --bones 3 --report ${OUT}/input-points_lines.json
  EXIT 0 STDERR "node 'cloud' mesh 'cloud' primitive 0: it draws points or lines, [^\n]*; left as morph targets"
         "node 'tufted' mesh 'tufted' primitive 1: it draws points or lines and is skinned"
         "\nsolve 2/2: node 'tufted'" STDERR_NOT "solve[^\n]*node 'cloud'"
  REMOVE ${OUT}/input-points_lines.glb ${OUT}/input-points_lines.json
  JSON ${OUT}/input-points_lines.json meshes EQUAL 3 max_error_relative LESS 1e-3)
list(APPEND input_validated points_left_as_morph_targets ${OUT}/input-points_lines.glb)
hyperskin_input_test(sparse_keys_input_keys_only ${INPUTS}/sparse_keys.glb 0.001 --bones 4 --key-tolerance 0 --quiet)
hyperskin_cli_test(input.sparse_keys_input_keys_only_between
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/input-sparse_keys_input_keys_only.glb.json keys_added EQUAL 0 max_error_between_keys_relative GREATER 0.02
  REQUIRES input.sparse_keys_input_keys_only)
# `report` reproduces what compress printed at the input's keys, and between them: at the midpoints of both files'
# keys, which are the input's and the added ones (the input's midpoints alone are keys of the output where
# compress added keys, and would show a fraction of the error between keys).
foreach(variant sparse_keys sparse_keys_input_keys_only)
  set(same e_rms rms max_error frames max_error_between_keys)
  hyperskin_cli_test(input.${variant}_reproduced
    ARGS report ${INPUTS}/sparse_keys.glb ${OUT}/input-${variant}.glb --json ${OUT}/input-${variant}-report.json
    EXIT 0 STDOUT "\nmax between keys +[0-9]" REMOVE ${OUT}/input-${variant}-report.json
    JSON_SAME ${OUT}/input-${variant}.glb.json ${OUT}/input-${variant}-report.json ${same}
    REQUIRES input.${variant})
endforeach()

# --- skinned and morphed on the same mesh; several clips; several primitives on one skeleton --------
# The solver reaches about RMS 0.031 %, 0.014 % (.glb and .gltf), 0.011 % of D.
hyperskin_input_test(skinned_morph ${INPUTS}/skinned_morph.gltf 0.001 --bones 3 --influences 3 --quiet)
hyperskin_input_test(multi_clip ${INPUTS}/multi_clip.glb 0.0005 --bones 3 --influences 3 --quiet)
set(OUTPUT_EXTENSION gltf)
hyperskin_input_test(multi_clip_gltf ${INPUTS}/multi_clip.glb 0.0005 --bones 3 --influences 3 --quiet)
hyperskin_input_test(shared_skeleton ${INPUTS}/shared_skeleton.glb 0.0005 --bones 3 --influences 3 --quiet)
# More than 4 influences are written as JOINTS_1/WEIGHTS_1, which three.js ignores (it reads 4 per vertex and does
# not renormalise): multi_clip.glb at --bones 8 --influences 8 played in three.js 2.5 % of D off at a key against
# 0.004 % in the report. Compress says so, with the share of weight past the first four.
hyperskin_cli_test(input.more_than_4_influences_warned
  ARGS compress ${INPUTS}/multi_clip.glb -o ${OUT}/input-influences8.glb --bones 8 --influences 8
  EXIT 0 STDERR "Warning: [^\n]*node 'stalk' mesh 'stalk' primitive 0: [0-9]+ of 88 vertices have more than 4 influences \\(JOINTS_1/WEIGHTS_1, up to [0-9.]+% of a vertex's weight\\)[^\n]*three.js and other engines that read 4 per vertex ignore them"
  REMOVE ${OUT}/input-influences8.glb PRESENT ${OUT}/input-influences8.glb)
# A node scale of 0 (flattened.glb): solved and written as it is. Quantized positions (stored in the mesh's own
# space, through the inverse of that transform) cannot be: the file stores float positions, with a warning; Draco,
# which has no float form, is refused with exit 2 naming the input, before any output is written.
hyperskin_input_test(flattened ${INPUTS}/flattened.glb 0.001 --bones 3 --quiet)
hyperskin_cli_test(input.flattened_quantized
  ARGS compress ${INPUTS}/flattened.glb -o ${OUT}/input-flattened-q.glb --quantize-mesh --bones 3
  EXIT 0 STDERR "Warning: [^\n]*flattened\\.glb: [^\n]*world transform is singular[^\n]*float positions"
  REMOVE ${OUT}/input-flattened-q.glb PRESENT ${OUT}/input-flattened-q.glb)
if(HYPERSKIN_WITH_DRACO)
  hyperskin_cli_test(input.flattened_draco
    ARGS compress ${INPUTS}/flattened.glb -o ${OUT}/input-flattened-d.glb --compress draco --bones 3 --quiet
    EXIT 2 STDERR "^Error: [^\n]*flattened\\.glb: [^\n]*world transform is singular"
    REMOVE ${OUT}/input-flattened-d.glb ABSENT ${OUT}/input-flattened-d.glb)
endif()
# Clip 'late' animates nothing (its channel has no node): the output leaves it out, so 'snap' is its animation 1;
# compress compares it with the input's animation 2.
hyperskin_input_test(nodeless_clip ${INPUTS}/nodeless_clip.glb 0.0005 --bones 3 --influences 3 --quiet)
# `report INPUT OUTPUT` finds 'snap' by its name, not its index, and reproduces what compress printed, between the
# keys too.
hyperskin_cli_test(input.nodeless_clip_reproduced
  ARGS report ${INPUTS}/nodeless_clip.glb ${OUT}/input-nodeless_clip.glb --json ${OUT}/input-nodeless_clip-report.json
  EXIT 0 STDOUT "\ne_rms +[0-9]" REMOVE ${OUT}/input-nodeless_clip-report.json
  JSON_SAME ${OUT}/input-nodeless_clip.glb.json ${OUT}/input-nodeless_clip-report.json
            e_rms rms max_error max_error_between_keys vertices frames
  REQUIRES input.nodeless_clip)
hyperskin_cli_test(input.shared_skeleton_report
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/input-shared_skeleton.glb.json meshes EQUAL 3 vertices EQUAL 136
  REQUIRES input.shared_skeleton)

# --- one morph-target mesh shown by two nodes, each morphed by its own channel ----------------------
# Both are solved; the second gets a copy of the mesh as read, not of the first one's quantized or reordered
# primitive (whose positions are in other units or another order). The solver reaches about RMS 8e-6 of D (each
# option).
hyperskin_input_test(shared_mesh ${INPUTS}/shared_mesh.glb 1e-4 --bones 3 --influences 3 --quiet)
hyperskin_input_test(shared_mesh_quantized ${INPUTS}/shared_mesh.glb 1e-4 --bones 3 --influences 3 --quantize-mesh --quiet)
if(HYPERSKIN_WITH_MESHOPT)
  hyperskin_input_test(shared_mesh_meshopt ${INPUTS}/shared_mesh.glb 1e-4 --bones 3 --influences 3 --compress meshopt
    --quiet)
endif()
if(HYPERSKIN_WITH_DRACO)
  hyperskin_input_test(shared_mesh_draco ${INPUTS}/shared_mesh.glb 1e-4 --bones 3 --influences 3 --compress draco
    --quantize-mesh --quiet)
endif()
# default_weights.glb: mesh.weights [0.6, 0.3]; the joints' own TRS hold that blend, which engines show without
# animation and in clip 'bob' (InputKinds.DefaultMorphWeightsAreTheStillPose checks the pose; here the validator).
if(HYPERSKIN_WITH_MESHOPT)
  hyperskin_input_test(default_weights_meshopt ${INPUTS}/default_weights.glb 1e-4 --bones 4 --compress meshopt
    --quantize-mesh --quiet)
endif()
# With --max-error the pose without animation is bounded too: one bone cannot hold the default blend (5.6 % of
# D off), so one more target, at default weight 1 and 0 at every key, corrects it (to round-off).
hyperskin_input_test(default_weights_still_correction ${INPUTS}/default_weights.glb 1e-3 --bones 1
  --max-error 0.001 --quiet)
hyperskin_cli_test(input.default_weights_still_bound
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/input-default_weights_still_correction.glb.json max_error_still_relative LESS 0.00101
       max_error_relative LESS 0.00101 correction_targets GREATER 0
  REQUIRES input.default_weights_still_correction)
hyperskin_cli_test(input.shared_mesh_report
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/input-shared_mesh_quantized.glb.json meshes EQUAL 2 vertices EQUAL 144 max_error_relative LESS 1e-3
  REQUIRES input.shared_mesh_quantized)

# --- the same animation as GLB, .gltf with external .bin files, .gltf with data: URIs --------------
# All three give the same report (about RMS 2.4e-8 of D).
foreach(container wave.glb wave.gltf wave-embedded.gltf)
  string(REPLACE "." "_" name "container_${container}")
  hyperskin_input_test(${name} ${INPUTS}/containers/${container} 1e-6 --bones 3 --influences 3 --threads 1 --quiet
                       --no-quantize-mesh)
endforeach()
foreach(other container_wave_gltf container_wave-embedded_gltf)
  hyperskin_cli_test(input.${other}_same_as_glb
    COMMAND ${CMAKE_COMMAND} -E true EXIT 0
    JSON_SAME ${OUT}/input-container_wave_glb.glb.json ${OUT}/input-${other}.glb.json
              e_rms rms max_error kg_error vertices frames morph_target_bytes
    REQUIRES "input.container_wave_glb;input.${other}")
endforeach()

# --- an animation that moves no mesh ------------------------------------------------------------
# passthrough.gltf: of four mesh instances only 'moving' is solved; the rest pass through.
hyperskin_input_test(passthrough ${INPUTS}/passthrough.gltf 1e-6 --bones 2 --influences 2 --no-quantize-mesh)
hyperskin_cli_test(input.passthrough_counts
  ARGS compress ${INPUTS}/passthrough.gltf -o ${OUT}/input-passthrough-counts.glb --bones 2 --influences 2
       --report ${OUT}/input-passthrough-counts.json
  EXIT 0 STDERR "import: 4 instance\\(s\\), 1 animated" "solve: node 'moving' mesh 'pushed' primitive 0"
  STDERR_NOT "solve[^\n]*(still_morph|still_node|'static')"
  REMOVE ${OUT}/input-passthrough-counts.glb ${OUT}/input-passthrough-counts.json
  JSON ${OUT}/input-passthrough-counts.json meshes EQUAL 1 vertices EQUAL 30)
# static_only.gltf: the animation moves only an empty node, so there is nothing to skin: the file is written
# through unsolved (exit 0, a warning, a report of 0 meshes), and the output is valid.
hyperskin_cli_test(input.static_only
  ARGS compress ${INPUTS}/static_only.gltf -o ${OUT}/input-static_only.glb --report ${OUT}/input-static_only.json
  EXIT 0 STDERR "Warning: [^\n]*static_only\\.gltf: no animation moves a mesh: nothing to skin; written through unsolved"
  STDERR_NOT "Error"
  REMOVE ${OUT}/input-static_only.glb ${OUT}/input-static_only.json
  PRESENT ${OUT}/input-static_only.glb ${OUT}/input-static_only.json
  JSON ${OUT}/input-static_only.json meshes EQUAL 0 output_bytes GREATER 0
  SETUP input.static_only)
list(APPEND input_validated static_only ${OUT}/input-static_only.glb)
# The same for an OBJ sequence whose frames are all equal (static_obj/): the mesh is written, unsolved.
hyperskin_cli_test(input.static_obj
  ARGS compress ${INPUTS}/static_obj -o ${OUT}/input-static_obj.glb --report ${OUT}/input-static_obj.json
  EXIT 0 STDERR "Warning: [^\n]*static_obj: no animation moves a mesh" STDERR_NOT "Error"
  REMOVE ${OUT}/input-static_obj.glb ${OUT}/input-static_obj.json
  PRESENT ${OUT}/input-static_obj.glb ${OUT}/input-static_obj.json
  JSON ${OUT}/input-static_obj.json meshes EQUAL 0 output_bytes GREATER 0
  SETUP input.static_obj)
list(APPEND input_validated static_obj ${OUT}/input-static_obj.glb)

# --- compressed and quantized input (tests/data/compressed) -------------------------------------
# The solver reaches about (RMS, % of D): mesh quantization 0.021, meshopt 0.019, meshopt skin 2e-6, Draco 0.017,
# Draco skin (the Fox, 4 bones) 1.0, Draco SimpleSkin (whose joint node is `{}`, which tinygltf 2.7 writes
# as null unless the exporter puts the `{}` back) 1e-4.
hyperskin_input_test(mesh_quantization ${DATA}/compressed/cylinder-poses-1.gltf-transform-quantize.glb 0.001
  --bones 4 --quiet)
if(HYPERSKIN_WITH_MESHOPT)
  hyperskin_input_test(meshopt ${DATA}/compressed/cylinder-poses-1.gltfpack-cc.glb 0.001 --bones 4 --quiet)
  hyperskin_input_test(meshopt_skin ${DATA}/compressed/SimpleSkin.gltfpack-cc.glb 0.001
    --bones 2 --influences 2 --quiet)
endif()
if(HYPERSKIN_WITH_DRACO)
  hyperskin_input_test(draco ${DATA}/compressed/cylinder-poses-1.gltf-transform-draco.glb 0.001 --bones 4 --quiet)
  hyperskin_input_test(draco_empty_node ${DATA}/compressed/SimpleSkin.gltf-transform-draco.glb 0.001
    --bones 2 --influences 2 --quiet)
  set(HYPERSKIN_INPUT_TEST_EXTRA LABELS slow TIMEOUT 300)
  hyperskin_input_test(draco_skin ${DATA}/compressed/Fox.gltf-transform-draco.glb 0.03 --bones 4 --quiet)
endif()

# --- Khronos glTF validator on every generated input and every output ------------------------------
if(HYPERSKIN_VALIDATE)
  file(GLOB_RECURSE generated_inputs LIST_DIRECTORIES false ${INPUTS}/*.glb ${INPUTS}/*.gltf)
  foreach(input ${generated_inputs})
    file(RELATIVE_PATH rel ${INPUTS} ${input})
    string(REGEX REPLACE "[^A-Za-z0-9_.-]" "_" rel "${rel}")
    hyperskin_cli_test(input.validate_input.${rel}
      COMMAND ${HYPERSKIN_VALIDATE} ${input}
      EXIT 0 STDOUT ": 0 errors" LABELS validator)
  endforeach()
  while(input_validated)
    list(POP_FRONT input_validated name output)
    set(labels validator)
    if(name IN_LIST input_slow)
      list(APPEND labels slow)  # so that -LE slow does not pull in the slow run as its fixture
    endif()
    hyperskin_cli_test(input.validate.${name}
      COMMAND ${HYPERSKIN_VALIDATE} ${output}
      EXIT 0 STDOUT ": 0 errors" REQUIRES input.${name} LABELS ${labels})
  endwhile()
endif()
# Morph targets under the skin are stored in the mesh's own space too: refused at once for a singular node.
hyperskin_cli_test(input.flattened_targets
  ARGS compress ${INPUTS}/flattened.glb -o ${OUT}/input-flattened-t.glb --residual-targets 3 --bones 3 --quiet
  EXIT 2 STDERR "^Error: [^\n]*flattened\\.glb: [^\n]*morph targets cannot be stored"
  REMOVE ${OUT}/input-flattened-t.glb ABSENT ${OUT}/input-flattened-t.glb)

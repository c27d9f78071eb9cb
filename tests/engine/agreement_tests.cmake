# hyperskin tests: engine agreement (label `agree`). Each output that the test suite writes is played by three.js
# (support/three_playback.mjs), by Blender (tools/blender_playback.py, where engine/blender_tests.cmake found a Blender
# that plays) and by hyperskin's own evaluation (support/sample_playback.cpp, ImportSettings::sample), each at every
# key time of every clip and at 240 Hz between the keys, into the playback format of three_playback.mjs; then
# support/compare_playback.mjs checks every pair: the largest vertex distance at the keys and between them within
# 1e-4 of the rest diagonal D (of the written file's animated instances, as sample_playback.cpp measures it).
# Included by tests/CMakeLists.txt after engine/blender_tests.cmake, whose HYPERSKIN_BLENDER_PLAYS it reads, and the
# cli/*.cmake files, whose outputs (and fixtures) it reuses; inputs that no other test compresses are compressed
# here (${OUT}/agree-NAME.glb).
# Not played by Blender, which cannot load them (Debian's Blender 3.4: no Draco library, no EXT_meshopt_compression):
# outputs with --compress draco or meshopt; three.js and hyperskin still play them.
# Tests, per output NAME: agree.NAME.{three,hyperskin,blender} (the playbacks, ${OUT}/agree-NAME.PLAYER.bin) and
# agree.NAME.three_vs_hyperskin, agree.NAME.blender_vs_hyperskin, agree.NAME.blender_vs_three (the checks; their
# output, with --output-on-failure or -V, gives per clip the largest distance at keys and between keys in % of D).
if(NOT COMMAND hyperskin_cli_test)
  return()
endif()
if(NOT HYPERSKIN_NODE OR NOT EXISTS ${PROJECT_SOURCE_DIR}/node_modules/three/package.json)
  message(STATUS "hyperskin: engine-agreement tests off (they need node and three.js: run `npm ci` in "
                 "${PROJECT_SOURCE_DIR}, then re-run cmake)")
  return()
endif()

set(HYPERSKIN_AGREE_RATE 240)
set(HYPERSKIN_AGREE_THRESHOLD 1e-4)

# hyperskin_agreement(NAME FILE TEST [NO_BLENDER] [NO_THREE]): the playbacks and checks of FILE, which the test cli.TEST
# writes (its fixture is required; nothing is added where this build has no such test, e.g. a codec that is off).
# NO_BLENDER: Blender cannot load it. NO_THREE: three.js 0.187 cannot play what the file holds (more than 4
# influences: it reads JOINTS_0/WEIGHTS_0 only; morph weights of an InstancedMesh: it has none), valid glTF that
# Blender and hyperskin play as the specification says. Labels: agree, engine; blender where Blender plays; slow where TEST is slow or
# long (so that -LE slow does not pull in that run as a fixture).
function(hyperskin_agreement name file test)
  cmake_parse_arguments(PARSE_ARGV 3 A "NO_BLENDER;NO_THREE" "" "")
  if(NOT TEST cli.${test})
    return()
  endif()
  get_test_property(cli.${test} FIXTURES_SETUP fixture)
  get_test_property(cli.${test} LABELS test_labels)
  set(labels agree engine)
  foreach(label slow long)
    if(label IN_LIST test_labels)
      list(APPEND labels slow)
      break()
    endif()
  endforeach()
  set(base ${OUT}/agree-${name})
  set(players three hyperskin)
  if(A_NO_THREE)
    set(players hyperskin)
  endif()
  set(three_command ${HYPERSKIN_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/support/three_playback.mjs)
  set(hyperskin_command $<TARGET_FILE:hyperskin_sample_playback>)
  set(hyperskin_extra --diagonal ${base}.diagonal.json)
  if(HYPERSKIN_BLENDER_PLAYS AND NOT A_NO_BLENDER)
    list(APPEND players blender)
    set(blender_command ${HYPERSKIN_BLENDER} -b --factory-startup --python-exit-code 1
                        --python ${PROJECT_SOURCE_DIR}/tools/blender_playback.py --)
  endif()
  foreach(player ${players})
    set(player_labels ${labels})
    if(player STREQUAL "blender")
      list(APPEND player_labels blender)
    endif()
    hyperskin_cli_test(agree.${name}.${player}
      COMMAND ${${player}_command} ${file} ${base}.${player}.bin --rate ${HYPERSKIN_AGREE_RATE} ${${player}_extra}
      EXIT 0 REMOVE ${base}.${player}.bin PRESENT ${base}.${player}.bin
      REQUIRES ${fixture} SETUP agree.${name}.${player} TIMEOUT 120)
    set_property(TEST cli.agree.${name}.${player} PROPERTY LABELS ${player_labels})
  endforeach()
  # Every pair; the first named is compared with the second.
  foreach(pair three_vs_hyperskin blender_vs_hyperskin blender_vs_three)
    string(REPLACE "_vs_" ";" two ${pair})
    list(GET two 0 a)
    list(GET two 1 b)
    if(NOT a IN_LIST players OR NOT b IN_LIST players)
      continue()
    endif()
    set(pair_labels ${labels})
    if(a STREQUAL "blender")
      list(APPEND pair_labels blender)
    endif()
    hyperskin_cli_test(agree.${name}.${pair}
      COMMAND ${HYPERSKIN_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/support/compare_playback.mjs
              --threshold ${HYPERSKIN_AGREE_THRESHOLD} --report ${base}.diagonal.json
              ${a}=${base}.${a}.bin ${b}=${base}.${b}.bin
      EXIT 0 STDOUT "ok   ${a} vs ${b}: at keys"
      REQUIRES "agree.${name}.${a};agree.${name}.${b};agree.${name}.hyperskin")
    set_property(TEST cli.agree.${name}.${pair} PROPERTY LABELS ${pair_labels})
  endforeach()
endfunction()

# hyperskin_agreement_compress(NAME INPUT [NO_BLENDER] [NO_THREE] [ARGS flags...]): compresses INPUT to ${OUT}/agree-NAME.glb
# (a test of its own, for the inputs no other test compresses with a fixture), then hyperskin_agreement().
function(hyperskin_agreement_compress name input)
  cmake_parse_arguments(PARSE_ARGV 2 A "NO_BLENDER;NO_THREE" "" "ARGS")
  set(output ${OUT}/agree-${name}.glb)
  # Every animated mesh skinned: the skin is what the engines are checked on.
  hyperskin_cli_test(agree.${name}.compress ARGS compress ${input} -o ${output} --quiet --reskin --always-skin ${A_ARGS}
    EXIT 0 REMOVE ${output} PRESENT ${output} SETUP agree.${name}.compress TIMEOUT 300)
  set_property(TEST cli.agree.${name}.compress PROPERTY LABELS cli agree)
  set(options "")
  foreach(option NO_BLENDER NO_THREE)
    if(A_${option})
      list(APPEND options ${option})
    endif()
  endforeach()
  hyperskin_agreement(${name} ${output} agree.${name}.compress ${options})
endfunction()

# --- the sample: what cli/cli_tests.cmake writes ------------------------------------------------------------------
hyperskin_agreement(tentacle ${OUT}/tentacle.glb compress.tentacle)
hyperskin_agreement(tentacle_gltf_16bit ${OUT}/tentacle.gltf compress.tentacle_gltf_16bit)
hyperskin_agreement(tentacle_obj ${OUT}/tentacle-obj.glb compress.tentacle_obj)
hyperskin_agreement(cylinder ${OUT}/cylinder.glb compress.cylinder)
hyperskin_agreement(morph_cube ${OUT}/morph-cube.glb compress.morph_cube)
hyperskin_agreement(two_weight_sets ${OUT}/two-sets.glb compress.two_weight_sets NO_THREE)
hyperskin_agreement(residual_targets ${OUT}/residual-targets.glb compress.residual_targets NO_BLENDER)
hyperskin_agreement(key_corrections ${OUT}/key-corrections.glb compress.key_corrections NO_BLENDER)
hyperskin_agreement(key_corrections_fallback ${OUT}/key-corrections-fallback-1.glb compress.key_corrections_fallback_1
  NO_BLENDER)
hyperskin_agreement(short_rotations ${OUT}/short-rotations.glb compress.short_rotations NO_BLENDER)
hyperskin_agreement(kept_order ${OUT}/kept-order.glb compress.keep_vertex_order NO_BLENDER)
# --compress / --quantize-mesh / --transforms: every combination as .glb, and the uncompressed ones as .gltf too,
# but for those that are byte for byte another one played here: affine bones are quantized by default, so
# options_affine_none_glb and options_affine_none_quantized_glb are tentacle.glb, and each other affine _quantized
# file is the one without.
foreach(transforms affine rigid)
  foreach(compress none meshopt draco)
    foreach(quantized "" "_quantized")
      foreach(extension glb gltf)
        set(name options_${transforms}_${compress}${quantized}_${extension})
        if(name MATCHES "^options_affine_(none_(quantized_)?glb|none_quantized_gltf|(meshopt|draco)_quantized_glb)$")
          continue()
        endif()
        if(compress STREQUAL "none")
          hyperskin_agreement(${name} ${OUT}/${name}.${extension} compress.${name})
        elseif(extension STREQUAL "glb")
          hyperskin_agreement(${name} ${OUT}/${name}.${extension} compress.${name} NO_BLENDER)
        endif()
      endforeach()
    endforeach()
  endforeach()
endforeach()
# What engine/blender_tests.cmake writes for Blender: 16-bit weights, residual targets and key corrections without
# meshopt (its affine, rigid, quantized_mesh and gltf files are tentacle.glb, options_rigid_none_glb.glb,
# tentacle.glb and options_affine_none_gltf.gltf byte for byte).
foreach(variant weights16 residual_targets residual_targets_quantized key_corrections key_corrections_fallback)
  hyperskin_agreement(blender_${variant} ${OUT}/blender-${variant}.glb blender.${variant}.compress)
endforeach()

# --- the inputs: what cli/input_tests.cmake writes --------------------------------------------------------------
foreach(name skinned_8_to_3_bones fox_24_to_8_bones sparse_keys sparse_keys_input_keys_only skinned_morph multi_clip
             shared_skeleton flattened nodeless_clip shared_mesh default_weights_still_correction
             container_wave_glb passthrough mesh_quantization meshopt draco draco_empty_node draco_skin)
  hyperskin_agreement(input_${name} ${OUT}/input-${name}.glb input.${name})
endforeach()
# SimpleSkin through gltfpack: its two affine bones nearly collapse (scales about 1.2e-4, 1.2e-4, 1), and Blender's
# float32 bone matrices turn that into 0.07 % of D between it and three.js (which agrees with hyperskin to 1e-5 %):
# an open limit of affine bones that nearly collapse, so Blender is not checked on it.
hyperskin_agreement(input_meshopt_skin ${OUT}/input-meshopt_skin.glb input.meshopt_skin NO_BLENDER)
# Left out as byte for byte another: input-shared_mesh_quantized.glb (input-shared_mesh.glb: quantized by default),
# input-container_wave_gltf.glb and input-container_wave-embedded_gltf.glb (input-container_wave_glb.glb).
hyperskin_agreement(input_multi_clip_gltf ${OUT}/input-multi_clip_gltf.gltf input.multi_clip_gltf)
foreach(name shared_mesh_meshopt default_weights_meshopt)
  hyperskin_agreement(input_${name} ${OUT}/input-${name}.glb input.${name} NO_BLENDER)
endforeach()
hyperskin_agreement(input_shared_mesh_draco ${OUT}/input-shared_mesh_draco.glb input.shared_mesh_draco NO_BLENDER)

# --- the inputs that no other test compresses to a file of its own ---------------------------------------------
set(INPUTS ${DATA}/inputs)
set(SAMPLES_GLTF ${DATA}/gltf-samples)
foreach(input animation_pointer armature mirrored node_weights scale_channels)
  hyperskin_agreement_compress(input_${input} ${INPUTS}/${input}.glb ARGS --bones 3)
endforeach()
# Played by one engine only, each for a limit of the other that compress warns about:
# - instanced: three.js gives an InstancedMesh no morph weights (it plays the input unmorphed too);
# - points_lines: the LINES primitive of node 'tufted' is skinned with its node's triangles, which three.js draws
#   unskinned (44 % of D off, as compress warns); Blender plays it as glTF says;
# - step_mix: a STEP jump is written as a key one float step (7e-8 s) below the jump, an instant Blender's frame
#   numbers cannot tell from the jump itself (it is 80 % of D off there and agrees everywhere else).
hyperskin_agreement_compress(input_instanced ${INPUTS}/instanced.glb NO_THREE ARGS --bones 3)
hyperskin_agreement_compress(input_points_lines ${INPUTS}/points_lines.glb NO_THREE ARGS --bones 3)
hyperskin_agreement_compress(input_step_mix ${INPUTS}/step_mix.glb NO_BLENDER ARGS --bones 3)
# Left out: MorphPrimitivesTest and tinygltf's singleBlendshapeCube_sparse, which have no animation (written through
# unsolved), and MorphStressTest (1504 vertices, 531 keys over 17.7 s: its compress and three playbacks at 240 Hz take
# about a minute of CPU, a quarter of what all the others take together).
hyperskin_agreement_compress(sample_simple_morph ${SAMPLES_GLTF}/SimpleMorph/SimpleMorph.gltf)
hyperskin_agreement_compress(sample_simple_skin ${SAMPLES_GLTF}/SimpleSkin/SimpleSkin.gltf ARGS --bones 2)

# --- what the plain command keeps (cli/choice_tests.cmake) ----------------------------------------------------------
# AnimatedMorphCube kept as quantized morph targets under a dequantizing child node.
hyperskin_agreement(choice_cube_quantized ${OUT}/choice-cube-quantized.glb choice.morph_cube_quantized)

# hyperskin tests: Blender, a second engine, plays the output as hyperskin evaluates it (label `blender`;
# added when Debian's `blender` and python3-numpy are installed at configure time, which CI does not do).
# Included by tests/CMakeLists.txt after support/cli_test.cmake, whose hyperskin_cli_test() it uses.
# tools/blender_playback.py imports the file with Blender's bundled glTF importer and writes the evaluated
# vertices at each key time as OBJ frames; `hyperskin report` compares them with its own evaluation of the
# file: they agree to about 3e-7 of D on the tentacle, every variant.
# Not tested because Debian's Blender 3.4 cannot load them: --compress draco (its Draco library is not
# packaged) and --compress meshopt (the importer has no EXT_meshopt_compression).
if(NOT COMMAND hyperskin_cli_test)
  return()
endif()
find_program(HYPERSKIN_BLENDER blender)
if(NOT HYPERSKIN_BLENDER)
  return()
endif()
# Debian's Blender runs the system Python, and the playback script needs numpy (python3-numpy is only a recommends of
# blender: without it every playback fails).
execute_process(COMMAND ${HYPERSKIN_BLENDER} -b --factory-startup --python-exit-code 1 --python-expr "import numpy"
                RESULT_VARIABLE blender_numpy OUTPUT_QUIET ERROR_QUIET TIMEOUT 60)
if(NOT blender_numpy EQUAL 0)
  message(STATUS "Blender tests left out: ${HYPERSKIN_BLENDER} cannot import numpy (apt-get install python3-numpy)")
  return()
endif()
# Blender plays here: engine/agreement_tests.cmake (included next) adds its Blender playbacks.
set(HYPERSKIN_BLENDER_PLAYS ON)

# residual_targets: 3 morph targets under a 4-bone skin, weights in [0, 1] (Blender clamps negative ones); no keys
# added (the playback reads keys on the 30 fps grid); with --quantize-mesh the targets are SHORT position units.
# key_corrections: sparse morph targets (BYTE / SHORT position units over zeros), one per key.
# key_corrections_fallback: 3 bones, some vertices at one more joint at the identity, placed by the corrections
# alone (fallBackToIdentity).
foreach(variant "affine" "rigid;--transforms;rigid" "quantized_mesh;--quantize-mesh" "weights16;--weight-bits;16"
                "gltf" "residual_targets;--bones;4;--residual-targets;3;--key-tolerance;0"
                "residual_targets_quantized;--bones;4;--residual-targets;3;--key-tolerance;0;--quantize-mesh;--position-bits;12"
                "key_corrections;--bones;4;--max-error;0.002;--key-tolerance;0;--quantize-mesh;--position-bits;12"
                "key_corrections_fallback;--bones;3;--max-error;0.002;--key-tolerance;0;--quantize-mesh;--position-bits;12")
  list(POP_FRONT variant name)
  set(extension glb)
  if(name STREQUAL "gltf")
    set(extension gltf)
  endif()
  set(output ${OUT}/blender-${name}.${extension})
  hyperskin_cli_test(blender.${name}.compress
    ARGS compress ${SAMPLES}/tentacle.glb -o ${output} --quiet --always-skin ${variant}
    EXIT 0 REMOVE ${output} PRESENT ${output} SETUP blender.${name}.compress LABELS blender)
  hyperskin_cli_test(blender.${name}.play
    COMMAND ${HYPERSKIN_BLENDER} -b --factory-startup --python-exit-code 1
            --python ${PROJECT_SOURCE_DIR}/tools/blender_playback.py -- ${output} ${OUT}/blender-${name}
    EXIT 0 STDOUT "blender_playback.py: 40 frames of 1 mesh object\\(s\\) written"
    REMOVE ${OUT}/blender-${name} SETUP blender.${name}.play REQUIRES blender.${name}.compress
    LABELS blender TIMEOUT 120)
  hyperskin_cli_test(blender.${name}.agrees
    ARGS report ${OUT}/blender-${name} ${output} --match-vertices --json ${OUT}/blender-${name}.json
    EXIT 0 REMOVE ${OUT}/blender-${name}.json
    JSON ${OUT}/blender-${name}.json max_error_relative LESS 1e-5 vertices EQUAL 290 frames EQUAL 40
    REQUIRES "blender.${name}.compress;blender.${name}.play" LABELS blender)
endforeach()

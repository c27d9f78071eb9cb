# hyperskin tests: what the plain command writes for each mesh (included by tests/CMakeLists.txt after
# support/cli_test.cmake). A mesh is skinned only where the skin makes the file smaller than keeping the mesh as the
# input has it (its morph targets, or its skin or node animation); a mesh that only a skin or its node moves is kept
# unless --reskin; the file written is never larger than the input, where the input itself is a valid result.
if(NOT COMMAND hyperskin_cli_test)
  return()
endif()

set(CUBE ${DATA}/gltf-samples/AnimatedMorphCube/AnimatedMorphCube.gltf)  # 24 vertices, 2 targets, 127 keys
set(CHAIN ${DATA}/inputs/skinned_chain.glb)                               # 120 vertices, 8 joints, two clips

# AnimatedMorphCube (8,905 bytes with its .bin): a 4-bone skin writes about 130 KB; its two morph targets, kept
# (and quantized, below), about 5 KB, within half a grid step at every key and between them.
hyperskin_cli_test(choice.morph_cube_kept
  ARGS compress ${CUBE} -o ${OUT}/choice-cube.glb --bones 4 --report ${OUT}/choice-cube.json
  EXIT 0 STDOUT "\nmesh 0 +kept +node 'AnimatedMorphCube' mesh 'Cube' primitive 0: kept as the input has it: [0-9]+ bytes of file against [0-9]+ skinned"
         "every animated mesh kept as the input has it"
  STDERR "choose: node 'AnimatedMorphCube'"
  STDERR_NOT "Warning: [^\n]*more than the input"
  REMOVE ${OUT}/choice-cube.glb ${OUT}/choice-cube.json PRESENT ${OUT}/choice-cube.glb
  JSON ${OUT}/choice-cube.json output_bytes LESS 8905 bones EQUAL 0 meshes EQUAL 1 max_error_relative LESS 1e-5
       normal_max_degrees LESS 1
  SETUP choice.morph_cube_kept)
# Forced to skin it, the file is larger than the input, and a warning says why.
hyperskin_cli_test(choice.morph_cube_always_skin
  ARGS compress ${CUBE} -o ${OUT}/choice-cube-skin.glb --bones 4 --always-skin --report ${OUT}/choice-cube-skin.json
  EXIT 0 STDOUT "\nmesh 0 +skin, 4 bones "
  STDERR "Warning: [^\n]*choice-cube-skin\\.glb: the written file has [0-9]+ bytes, more than the input's 8905: --always-skin skins every mesh"
  REMOVE ${OUT}/choice-cube-skin.glb ${OUT}/choice-cube-skin.json PRESENT ${OUT}/choice-cube-skin.glb
  JSON ${OUT}/choice-cube-skin.json output_bytes GREATER 8905 bones EQUAL 4)

# A skinned input is kept as it is by default: rewritten, here 4 bytes smaller.
hyperskin_cli_test(choice.skinned_kept
  ARGS compress ${CHAIN} -o ${OUT}/choice-chain.glb --report ${OUT}/choice-chain.json
  EXIT 0 STDERR "solve: node 'tube' mesh 'tube' primitive 0: its skin alone moves it in the input; kept as it is \\(--reskin solves it\\)"
  STDERR_NOT "Warning"
  REMOVE ${OUT}/choice-chain.glb ${OUT}/choice-chain.json PRESENT ${OUT}/choice-chain.glb
  JSON ${OUT}/choice-chain.json output_bytes LESS 10064 bones EQUAL 0 meshes EQUAL 1 max_error_relative EQUAL 0)
# Where the file written would be no smaller than the input (the Fox: 164,964 against 162,852 bytes), the input's own
# bytes are the output.
hyperskin_cli_test(choice.fox_is_the_input
  ARGS compress ${DATA}/gltf-samples/Fox/Fox.glb -o ${OUT}/choice-fox.glb --report ${OUT}/choice-fox.json
  EXIT 0 STDOUT "\nmesh 0 +kept +node 'fox' mesh 'fox1' primitive 0: the input file as it is: 162852 bytes against [0-9]+ written"
  STDERR "choose: the input \\(162852 bytes\\) is no larger than the file written" STDERR_NOT "Warning"
  REMOVE ${OUT}/choice-fox.glb ${OUT}/choice-fox.json PRESENT ${OUT}/choice-fox.glb
  JSON ${OUT}/choice-fox.json output_bytes EQUAL 162852 bones EQUAL 0 max_error_relative EQUAL 0
  SETUP choice.fox_is_the_input)
hyperskin_cli_test(choice.fox_is_the_input_bytes
  COMMAND ${CMAKE_COMMAND} -E compare_files ${DATA}/gltf-samples/Fox/Fox.glb ${OUT}/choice-fox.glb EXIT 0
  REQUIRES choice.fox_is_the_input)
# With meshopt the kept skin is compressed: smaller than the input, not a copy of it.
if(HYPERSKIN_WITH_MESHOPT)
  hyperskin_cli_test(choice.skinned_kept_meshopt
    ARGS compress ${CHAIN} -o ${OUT}/choice-chain-meshopt.glb --compress meshopt --report ${OUT}/choice-chain-meshopt.json
    EXIT 0 STDOUT "\nmesh 0 +kept +node 'tube' mesh 'tube' primitive 0: its skin alone moves it"
    REMOVE ${OUT}/choice-chain-meshopt.glb ${OUT}/choice-chain-meshopt.json PRESENT ${OUT}/choice-chain-meshopt.glb
    JSON ${OUT}/choice-chain-meshopt.json output_bytes LESS 10064 bones EQUAL 0 max_error_relative LESS 1e-6)
endif()
# --reskin solves it, and writes the skin only where it pays: here both files are measured and the smaller taken.
hyperskin_cli_test(choice.skinned_reskin
  ARGS compress ${CHAIN} -o ${OUT}/choice-chain-reskin.glb --reskin --bones 3 --report ${OUT}/choice-chain-reskin.json
  EXIT 0 STDOUT "\nmesh 0 +(skin, 3 bones|kept) +node 'tube' mesh 'tube' primitive 0: [^\n]*[0-9]+ bytes (of file )?against [0-9]+"
  STDERR "solve: node 'tube'"
  REMOVE ${OUT}/choice-chain-reskin.glb ${OUT}/choice-chain-reskin.json PRESENT ${OUT}/choice-chain-reskin.glb
  JSON ${OUT}/choice-chain-reskin.json output_bytes LESS 10065
  SETUP choice.skinned_reskin)
# --reskin --always-skin: the 3-bone skin is written whatever its size.
hyperskin_cli_test(choice.skinned_reskin_always
  ARGS compress ${CHAIN} -o ${OUT}/choice-chain-always.glb --reskin --always-skin --bones 3
       --report ${OUT}/choice-chain-always.json
  EXIT 0 STDOUT "\nmesh 0 +skin, 3 bones "
  REMOVE ${OUT}/choice-chain-always.glb ${OUT}/choice-chain-always.json PRESENT ${OUT}/choice-chain-always.glb
  JSON ${OUT}/choice-chain-always.json bones EQUAL 3 rms GREATER 0)

# A long morph-target animation is skinned: the tentacle's 16-bone skin is far smaller than its targets.
hyperskin_cli_test(choice.tentacle_skinned
  COMMAND ${CMAKE_COMMAND} -E true EXIT 0
  JSON ${OUT}/tentacle.glb.json bones EQUAL 16 output_bytes LESS 165924
  REQUIRES compressed.tentacle LABELS slow)

if(HYPERSKIN_VALIDATE)
  foreach(pair "morph_cube_kept;choice-cube.glb" "skinned_reskin;choice-chain-reskin.glb"
               "morph_cube_quantized;choice-cube-quantized.glb")
    list(GET pair 0 name)
    list(GET pair 1 file)
    hyperskin_cli_test(choice.validate.${name}
      COMMAND ${HYPERSKIN_VALIDATE} ${OUT}/${file}
      EXIT 0 STDOUT ": 0 errors" REQUIRES choice.${name} LABELS validator)
  endforeach()
endif()

# The kept cube's geometry in KHR_mesh_quantization integers, as gltfpack stores it (quantizeKeptMeshes): POSITION on a
# 16-bit grid whose dequantization is the TRS of a child node that shows the mesh, the targets in whole steps,
# normals, tangents and their deltas as normalized bytes. 5,088 bytes against 6,880 with the input's floats
# (--no-quantize-mesh); the largest error is about 2.7e-6 of the diagonal (half a grid step), the normals turn by
# at most 0.16 degrees (bytes).
hyperskin_cli_test(choice.morph_cube_quantized
  ARGS compress ${CUBE} -o ${OUT}/choice-cube-quantized.glb --report ${OUT}/choice-cube-quantized.json
  EXIT 0 STDOUT "\nmesh 0 +kept +node 'AnimatedMorphCube' mesh 'Cube' primitive 0: kept as the input has it"
  STDERR_NOT "Warning"
  REMOVE ${OUT}/choice-cube-quantized.glb ${OUT}/choice-cube-quantized.json PRESENT ${OUT}/choice-cube-quantized.glb
  JSON ${OUT}/choice-cube-quantized.json output_bytes LESS 5400 bones EQUAL 0 meshes EQUAL 1
       max_error_relative LESS 1e-5 max_error_between_keys_relative LESS 1e-5 normal_max_degrees LESS 1
  SETUP choice.morph_cube_quantized)
# --no-quantize-mesh keeps the input's floats: exact, and larger.
hyperskin_cli_test(choice.morph_cube_float
  ARGS compress ${CUBE} -o ${OUT}/choice-cube-float.glb --no-quantize-mesh --report ${OUT}/choice-cube-float.json
  EXIT 0 REMOVE ${OUT}/choice-cube-float.glb ${OUT}/choice-cube-float.json PRESENT ${OUT}/choice-cube-float.glb
  JSON ${OUT}/choice-cube-float.json output_bytes GREATER 6400 output_bytes LESS 8905 max_error_relative EQUAL 0)
if(HYPERSKIN_WITH_MESHOPT)
  # With meshopt: 5,820 bytes (the views' JSON outweighs what the codec saves on 24 vertices), against 6,616 with
  # the input's floats.
  hyperskin_cli_test(choice.morph_cube_quantized_meshopt
    ARGS compress ${CUBE} -o ${OUT}/choice-cube-quantized-meshopt.glb --compress meshopt
         --report ${OUT}/choice-cube-quantized-meshopt.json
    EXIT 0 STDOUT "\nmesh 0 +kept +node 'AnimatedMorphCube'" STDERR_NOT "Warning"
    REMOVE ${OUT}/choice-cube-quantized-meshopt.glb ${OUT}/choice-cube-quantized-meshopt.json
    PRESENT ${OUT}/choice-cube-quantized-meshopt.glb
    JSON ${OUT}/choice-cube-quantized-meshopt.json output_bytes LESS 6200 max_error_relative LESS 1e-5
    SETUP choice.morph_cube_quantized_meshopt)
endif()
if(HYPERSKIN_VALIDATE AND HYPERSKIN_WITH_MESHOPT)
  hyperskin_cli_test(choice.validate.morph_cube_quantized_meshopt
    COMMAND ${HYPERSKIN_VALIDATE} ${OUT}/choice-cube-quantized-meshopt.glb
    EXIT 0 STDOUT ": 0 errors" REQUIRES choice.morph_cube_quantized_meshopt LABELS validator)
endif()

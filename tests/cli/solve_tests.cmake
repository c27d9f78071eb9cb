# hyperskin tests: command-line checks of the solve options (--rms-error, --transforms) and of
# `report --match-vertices` (included by tests/CMakeLists.txt after support/cli_test.cmake, whose
# hyperskin_cli_test() and variables it uses). The label `long` marks whole solves of the sample at default
# settings, which take about a minute each under the sanitizers and read and write what the others do.
if(NOT COMMAND hyperskin_cli_test)
  return()
endif()

# --rms-error: the chosen count is printed and reported, and the written file meets the budget
# (rms_relative is measured on the file the command wrote).
hyperskin_cli_test(rms_error_meets_budget
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rms-error.glb --rms-error 0.002 --report ${OUT}/rms-error.json
  EXIT 0 STDERR "bones for --rms-error 0.002 \\(at most 128\\)" "solve: [0-9]+ bones"
  REMOVE ${OUT}/rms-error.glb ${OUT}/rms-error.json PRESENT ${OUT}/rms-error.glb
  JSON ${OUT}/rms-error.json rms_relative LESS 0.002 bones LESS 16 bones GREATER 1
       rounding_rms_before GREATER 0 rounding_rms_after GREATER 0 LABELS long)

# --max-error without --bones: the file is written at 4, 8, 16, ... bones until a file that meets the bound is larger
# than an earlier one; the smallest that meets it is kept. On the sample: 4 bones need more corrections and keys than
# the input weighs (kept whole), 8 bones meet it in about 35 KB, 16 in about 59 KB (the count stops there). The bound
# holds at and between keys, and the report states it.
hyperskin_cli_test(max_error_chooses_bones
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/max-error.glb --max-error 0.002 --report ${OUT}/max-error.json
  EXIT 0 STDERR "\nchoose: 4 bones: [0-9]+ bytes" "\nchoose: 8 bones: [0-9]+ bytes, meets the error targets"
         "\nchoose: 16 bones: [0-9]+ bytes, meets"
  STDERR_NOT "choose: 32 bones"
  STDOUT "\ntargets +met +max error 0.2% of diagonal at any moment" "\nmesh 0 +skin, 8 bones "
         "within --max-error 0.2 %"
  REMOVE ${OUT}/max-error.glb ${OUT}/max-error.json PRESENT ${OUT}/max-error.glb
  JSON ${OUT}/max-error.json max_error_relative LESS 0.002001 max_error_between_keys_relative LESS 0.002001
       max_error_target EQUAL 0.002 bones EQUAL 8 output_bytes LESS 59180)
# With --bones the count is the user's: one run.
hyperskin_cli_test(max_error_with_bones
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/max-error-16.glb --max-error 0.002 --bones 16
       --report ${OUT}/max-error-16.json
  EXIT 0 STDERR_NOT "choose: [0-9]+ bones"
  REMOVE ${OUT}/max-error-16.glb ${OUT}/max-error-16.json
  JSON ${OUT}/max-error-16.json bones EQUAL 16 max_error_relative LESS 0.002001
       max_error_between_keys_relative LESS 0.002001)

# The weight-rounding error before and after the quantize refit is reported; on the sample the refit
# removes most of it (about 3.0e-4 -> 1.3e-4 mesh units at 16 bones).
hyperskin_cli_test(rounding_error_reported
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rounding.glb --report ${OUT}/rounding.json
  EXIT 0 STDOUT "weight rounding +[0-9.e-]+ -> [0-9.e-]+ +mesh units"
  REMOVE ${OUT}/rounding.glb ${OUT}/rounding.json
  JSON ${OUT}/rounding.json rounding_rms_before GREATER 0.0002 rounding_rms_after LESS 0.00016 LABELS long)
# --iterations caps the refit: one iteration leaves the sample far from the default's E_RMS 0.070
# (about 0.62); out-of-range counts are usage errors.
hyperskin_cli_test(iterations_cap
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/iterations-1.glb --iterations 1 --report ${OUT}/iterations-1.json
  EXIT 0 REMOVE ${OUT}/iterations-1.glb ${OUT}/iterations-1.json
  JSON ${OUT}/iterations-1.json e_rms GREATER 0.3)
hyperskin_cli_test(iterations_default
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/iterations-default.glb --report ${OUT}/iterations-default.json
  EXIT 0 REMOVE ${OUT}/iterations-default.glb ${OUT}/iterations-default.json
  JSON ${OUT}/iterations-default.json e_rms LESS 0.1 LABELS long)
hyperskin_cli_test(iterations_bad_value
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/iterations-bad.glb --iterations 0
  EXIT 1 STDERR "--iterations: '0' is out of range" REMOVE ${OUT}/iterations-bad.glb ABSENT ${OUT}/iterations-bad.glb)
hyperskin_cli_test(rms_error_bad_value
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rms-error-bad.glb --rms-error -1
  EXIT 1 STDERR "--rms-error" REMOVE ${OUT}/rms-error-bad.glb ABSENT ${OUT}/rms-error-bad.glb)

# --transforms rigid: the file plays rigid bones and still reproduces the sample closely.
hyperskin_cli_test(rigid_bones
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rigid.glb --transforms rigid --report ${OUT}/rigid.json
  EXIT 0 REMOVE ${OUT}/rigid.glb ${OUT}/rigid.json PRESENT ${OUT}/rigid.glb
  JSON ${OUT}/rigid.json e_rms LESS 3 max_error_relative LESS 0.01 LABELS long)
hyperskin_cli_test(transforms_bad_value
  ARGS compress ${SAMPLES}/tentacle.glb -o ${OUT}/rigid-bad.glb --transforms wobbly
  EXIT 1 STDERR "--transforms" REMOVE ${OUT}/rigid-bad.glb ABSENT ${OUT}/rigid-bad.glb)

# report --match-vertices: gltfpack reorders the vertices, so only the matched comparison measures its
# quantization error (14-bit positions: far below 0.1 % of the diagonal); by index the same file looks
# like a different mesh.
set(GLTFPACK_TENTACLE ${DATA}/compressed/tentacle.gltfpack-cc.glb)
if(EXISTS ${GLTFPACK_TENTACLE})
  hyperskin_cli_test(report_match_vertices
    ARGS report ${SAMPLES}/tentacle.glb ${GLTFPACK_TENTACLE} --match-vertices --json ${OUT}/match.json
    EXIT 0 STDERR "vertices matched by position"
    REMOVE ${OUT}/match.json JSON ${OUT}/match.json rms_relative LESS 0.001 vertices EQUAL 290)
  hyperskin_cli_test(report_by_index_warns_of_reordering
    ARGS report ${SAMPLES}/tentacle.glb ${GLTFPACK_TENTACLE}
    EXIT 0 STDERR "first frame.*--match-vertices")
endif()

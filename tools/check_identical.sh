#!/usr/bin/env bash
# Byte-identity check of two hyperskin builds: runs OLD and NEW `compress` on every input of tests/data/inputs,
# the bundled sample (file and OBJ folder), and every .glb of CORPUS (optional), with each option set below, and
# compares the outputs with cmp. For a change that must not alter any output (a refactor).
#   tools/check_identical.sh OLD_BINARY NEW_BINARY [CORPUS_FOLDER]
# HYPERSKIN_CHECK_OPTIONS (optional): one extra option set, e.g. "--bones 4 --iterations 5".
# Exit 0: every output identical (or both runs failed with the same exit code); 1: some differ.
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[ $# -ge 2 ] || { echo "usage: $0 OLD_BINARY NEW_BINARY [CORPUS_FOLDER]" >&2; exit 2; }
old=$(realpath "$1") new=$(realpath "$2") corpus=${3:-}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

option_sets=("--bones 8 --iterations 40"
             "--bones 8 --iterations 40 --compress meshopt --quantize-mesh --residual-targets 4 --max-error 0.002")
[ -n "${HYPERSKIN_CHECK_OPTIONS:-}" ] && option_sets+=("$HYPERSKIN_CHECK_OPTIONS")
inputs=(tests/data/inputs/*.glb tests/data/inputs/*.gltf samples/tentacle.glb samples/tentacle-obj)
if [ -n "$corpus" ]; then
  for f in "$corpus"/*.glb; do inputs+=("$f"); done
fi

differ=0 same=0
for input in "${inputs[@]}"; do
  for options in "${option_sets[@]}"; do
    # shellcheck disable=SC2086
    "$old" compress "$input" -o "$work/old.glb" -q $options > "$work/old.txt" 2> /dev/null; old_code=$?
    # shellcheck disable=SC2086
    "$new" compress "$input" -o "$work/new.glb" -q $options > "$work/new.txt" 2> /dev/null; new_code=$?
    if [ "$old_code" -ne "$new_code" ]; then
      echo "DIFFER  $input [$options]: exit $old_code -> $new_code"; differ=$((differ + 1))
    elif [ "$old_code" -eq 0 ] && ! cmp -s "$work/old.glb" "$work/new.glb"; then
      echo "DIFFER  $input [$options]: $(stat -c %s "$work/old.glb") -> $(stat -c %s "$work/new.glb") bytes"
      differ=$((differ + 1))
    else
      same=$((same + 1))
    fi
    rm -f "$work/old.glb" "$work/new.glb"
  done
done
echo "$same identical, $differ differ"
[ "$differ" -eq 0 ]

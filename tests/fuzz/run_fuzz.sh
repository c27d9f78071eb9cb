#!/usr/bin/env bash
# Fuzzes the glTF importer for SECONDS seconds (default 60) with libFuzzer + ASan + UBSan.
# Builds tests/fuzz/fuzz_import with clang in build-fuzz, runs it on build-fuzz/corpus (seeded from
# tests/fuzz/seeds, grows across runs). Exits non-zero on a finding; the reproducer is left in
# build-fuzz/crashes/ (replay: build-fuzz/tests/fuzz/fuzz_import FILE).
# run_fuzz.sh SECONDS BUILD: uses the build folder BUILD instead, configured already with -DHYPERSKIN_FUZZ=ON
# (CI's sanitizer build: clang, -O1, assertions on), whose fuzz_import links the library built there.
# Needs: clang libclang-rt-14-dev libomp-dev (Debian 12), besides the library's own packages (Draco and
# meshoptimizer included: the compressed-input decoders are fuzzed as well).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."

seconds=${1:-60}
build=${2:-build-fuzz}
cxx=${CXX_FUZZ:-clang++}
command -v "$cxx" > /dev/null || { echo "run_fuzz.sh: $cxx not found: sudo apt-get install clang libclang-rt-14-dev libomp-dev" >&2; exit 2; }

start=$(date +%s)
mkdir -p "$build"
if [ -z "${2:-}" ]; then
  # Line tables only (-gline-tables-only, not -g): reports keep file and line, and the build takes less time.
  cmake -S . -B "$build" -DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -gline-tables-only -DNDEBUG" \
    -DHYPERSKIN_FUZZ=ON -DHYPERSKIN_BUILD_TESTS=OFF -DHYPERSKIN_BUILD_TOOLS=OFF \
    -DHYPERSKIN_WITH_DRACO=ON -DHYPERSKIN_WITH_MESHOPT=ON > "$build/configure.log" 2>&1 \
    || { cat "$build/configure.log" >&2; exit 2; }
fi
cmake --build "$build" --target fuzz_import -j"$(nproc)"
echo "== run_fuzz.sh: build took $(( $(date +%s) - start )) s"

mkdir -p "$build/corpus" "$build/crashes"
cp tests/fuzz/seeds/* "$build/corpus/"
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
echo "== run_fuzz.sh: fuzzing for $seconds s"
status=0
"$build/tests/fuzz/fuzz_import" "$build/corpus" -max_total_time="$seconds" -max_len=65536 -timeout=25 \
  -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$build/crashes/" || status=$?
if [ "$status" -ne 0 ]; then
  echo "== run_fuzz.sh: FINDING (exit $status); reproducer(s):" >&2
  ls -l "$build/crashes/" >&2
  exit 1
fi
echo "== run_fuzz.sh: no findings in $seconds s (total $(( $(date +%s) - start )) s)"

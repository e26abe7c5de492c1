#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) in BUILD_DIR and runs fuzz_decoders
# for SECONDS on a hand-built seed corpus. Exits non-zero on any finding.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=${1:?usage: run.sh BUILD_DIR SECONDS}
seconds=${2:-60}
cxx=$(command -v clang++-14 || command -v clang++)
cmake -S "$here" -B "$build" -G Ninja -DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$build" >/dev/null
corpus="$build/corpus"
rm -rf "$corpus" "$build/artifacts"
mkdir -p "$corpus" "$build/artifacts"
"$build/fuzz_seeds" "$corpus"
"$build/fuzz_decoders" "$corpus" -max_total_time="$seconds" -max_len=8192 -rss_limit_mb=2048 \
  -artifact_prefix="$build/artifacts/" -print_final_stats=1 2>&1 | tail -n 25
if ls "$build/artifacts/"* >/dev/null 2>&1; then
  echo "fuzz: findings in $build/artifacts" >&2
  exit 1
fi
echo "fuzz: ${seconds}s without a finding"

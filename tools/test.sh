#!/usr/bin/env bash
# The README's second command (and all that .ci/run does): installs what is needed, builds
# with warnings as errors, and runs the whole test suite, the 60 s fuzz run included, then the
# drivers', the pipeline's and the store's tests again under ASan + UBSan + LSan
# (tools/sanitize.sh units).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build="$root/build-test"
"$root/tools/install-deps.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPCESLAM_WERROR=ON >/dev/null
cmake --build "$build"
(cd "$build" && ctest --output-on-failure -j "$(nproc)")
"$root/tools/sanitize.sh" units

#!/usr/bin/env bash
# The test suite under the sanitizers, each stage failing on any report:
#   units    AddressSanitizer + UndefinedBehaviorSanitizer + LeakSanitizer on the tests of the
#            drivers, the pipeline, the store and the configuration engine: decoders, assembler, pcap, PCD, the real
#            captures, the odometry on simulated drives, the tile store. tools/test.sh (so CI)
#            runs this one; the configuration and the map files are fuzzed under the same
#            sanitizers there.
#            Two of the back end's tests are left to the Release suite here: the tilt rate's
#            estimate and its gate (3 and 4 back ends over a 300 s drive; 184 and 283 s under
#            the sanitizers, a third of the stage's test time, at stop 34). The rate in every edge
#            and its test every tenth solve run in the stage's other back-end tests; the solve
#            again with the rate kept, only in these two. A third, the injected GPS faults (a 30 m
#            jump, a frozen receiver, poor and late fixes: 266 of the stage's 837 s of test time
#            at stop 37, 39 s in Release), for the suite to stay well under 30 minutes; the
#            gate and the rejoin run under the sanitizers in the stage's other GPS tests, the frozen,
#            low-quality and stale branches in Release only.
#   address  the same sanitizers, the whole suite (the fuzz run excepted: it is built with ASan
#            and UBSan already)
#   thread   ThreadSanitizer on the threaded parts: the queues, the sensor driver, the map service, the back end,
#            DDS publishing and pceslamd's threads (oneTBB runs its loops on the calling thread in
#            this build: pipeline/include/pceslam/pipeline/parallel.hpp says why)
# usage: tools/sanitize.sh [units|address|thread]...   (default: address thread).
# Build trees: build-asan (units and address share it), build-tsan; clang at -O1, which compiles
# the heaviest file 1.4 times faster than GCC's Release build (BENCHMARK.md "Sanitizers").
# address and thread are not part of .ci/run: on 2 cores the address stage alone took 46 minutes,
# beyond CI's budget. Run them by hand before a change to threads or memory lands. Tests that
# assert real-time behaviour fail under the slowdown; units holds none.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
stages=("$@")
[ ${#stages[@]} -eq 0 ] && stages=(address thread)
jobs=$(nproc)
cxx=$(command -v clang++-14 || command -v clang++)
cc=$(command -v clang-14 || command -v clang)

configure() {  # DIR SANITIZERS
  cmake -S "$root" -B "$1" -G Ninja -DCMAKE_C_COMPILER="$cc" -DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O1 -DNDEBUG" \
    -DPCESLAM_WERROR=OFF -DPCESLAM_SANITIZE="$2" -DPCESLAM_TEST_TIMEOUT=3000 >/dev/null
}

# Set before the build too: it runs each test binary to list its test cases.
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:strict_string_checks=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
units=(test_drivers_unit test_drivers_regression test_pipeline test_store test_settings)

for stage in "${stages[@]}"; do
  case "$stage" in
    units)
      configure "$root/build-asan" address,undefined
      cmake --build "$root/build-asan" --target "${units[@]}"
      (cd "$root/build-asan" && ctest --output-on-failure -j "$jobs" -R "^($(IFS='|'; echo "${units[*]}")):" \
        -E '^test_pipeline:back end: (a systematic tilt per metre|the tilt rate is kept only where|a 30 m jump, a frozen receiver)')
      ;;
    address)
      configure "$root/build-asan" address,undefined
      cmake --build "$root/build-asan"
      (cd "$root/build-asan" && ctest --output-on-failure -j "$jobs" -E '^fuzz_')
      ;;
    thread)
      export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 suppressions=$root/tests/tsan.supp"
      configure "$root/build-tsan" thread
      targets=(test_drivers_unit test_drivers_integration test_map_service test_transport test_daemon test_pipeline
               test_store pceslamd pceslam-echo pceslam-replay pceslam-run)
      cmake --build "$root/build-tsan" --target "${targets[@]}"
      (cd "$root/build-tsan" && ctest --output-on-failure -j "$jobs" \
        -R '^(test_drivers_unit:|test_drivers_integration:|test_map_service:|test_transport:|test_daemon:|test_pipeline:.*(follows a simulated drive|local map|RAM radius|tile|back end)|test_store:.*(RAM radius|tile))')
      ;;
    *) echo "tools/sanitize.sh: unknown stage '$stage' (units, address or thread)" >&2; exit 2 ;;
  esac
done

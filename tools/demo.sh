#!/usr/bin/env bash
# The README's first command: installs what is needed, builds, and decodes a real VLP-16
# capture from ../shared/data, printing its sweeps and statistics.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/tools/install-deps.sh"
cmake -S "$root" -B "$root/build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$root/build"
capture="$root/../shared/data/velodyne-mrpt-testdata/sample_velodyne_vlp16_gps.pcap"
if [ ! -f "$capture" ]; then
  echo "demo: $capture not found (the demo needs ../shared beside the checkout)" >&2
  exit 1
fi
echo
echo "== pceslam-decode $capture"
"$root/build/tools/decode/pceslam-decode" "$capture"

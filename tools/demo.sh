#!/usr/bin/env bash
# The README's first command: installs what is needed, builds, simulates the 60 s `demo` drive
# (a VLP-16 and a GPS receiver on a car in a procedural town) and decodes it with our driver.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/tools/install-deps.sh"
cmake -S "$root" -B "$root/build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$root/build"
demo="$root/build/demo"
echo
echo "== pceslam-sim --scenario demo --seed 1 --out $demo"
"$root/build/tools/sim/pceslam-sim" --scenario demo --seed 1 --out "$demo"
echo
echo "== pceslam-decode $demo/drive.pcap"
"$root/build/tools/decode/pceslam-decode" "$demo/drive.pcap" | tail -n 8
echo
echo "ground truth: $demo/groundtruth.tum (TUM), $demo/groundtruth_geo.csv, sweeps in $demo/sweeps.csv"
echo "top-down view of the world and the route: $demo/overview.png"

#!/usr/bin/env bash
# The README's first command: installs what is needed, builds, simulates the 60 s `demo` drive
# (a VLP-16 and a GPS receiver on a car in a procedural town), decodes it with our driver, runs
# the SLAM pipeline over it and scores the trajectory against the simulator's ground truth.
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
echo "== pceslam-run --input pcap:$demo/drive.pcap --out $demo/estimate.tum --map $demo/map.pcd"
"$root/build/tools/run/pceslam-run" --input "pcap:$demo/drive.pcap" --out "$demo/estimate.tum" --map "$demo/map.pcd" \
  | grep -E '^(sweeps|sweeps_per_s|stage_total_median_ms|stage_total_p99_ms)='
echo
echo "== pceslam-eval $demo/estimate.tum $demo/groundtruth.tum --plot $demo/trajectory.png --map $demo/map.pcd"
"$root/build/tools/eval/pceslam-eval" "$demo/estimate.tum" "$demo/groundtruth.tum" --plot "$demo/trajectory.png" \
  --map "$demo/map.pcd" | grep -E '^(length_m|ate_rmse_m|ate_max_m|kitti_trans_pct|kitti_rot_deg_per_100m)='
echo
echo "ground truth: $demo/groundtruth.tum (TUM), $demo/groundtruth_geo.csv, sweeps in $demo/sweeps.csv"
echo "top-down view of the world and the route: $demo/overview.png"
echo "both trajectories (ground truth black, estimate red) over the map: $demo/trajectory.png"

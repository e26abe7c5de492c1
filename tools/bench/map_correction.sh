#!/usr/bin/env bash
# Localisation in the loop-closed map (issue 20; BENCHMARK "Localisation in the loop-closed map"):
# a simulated drive mapped by pceslamd twice, once moved to the back end's estimate at the stop
# (map.correct_at_stop, the default) and once left as the odometry built it, then a second pass
# over the same streets (its own noise and traffic) localised in each. Prints key=value lines:
# the map-frame RMSE against the truth of the mapping odometry, of the back end's final estimate
# (pceslam-run --out-final, and pceslamd's own, daemon_final), of each localisation, and the correction's figures from the log.
# usage: tools/bench/map_correction.sh [SCENARIO=demo] [PROFILE=real] [DURATION=60 (0: the whole scenario)] [GPS=false]
#        (more --set for pceslamd and pceslam-run's pipeline in MAP_CORRECTION_SET, space-separated)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
b=${PCESLAM_BUILD:-$root/build}
scenario=${1:-demo}; profile=${2:-real}; duration=${3:-60}; gps=${4:-false}
# MAP_CORRECTION_KEEP=DIR: the drives, maps, trajectories and logs are kept there.
if [ -n "${MAP_CORRECTION_KEEP:-}" ]; then work=$MAP_CORRECTION_KEEP; mkdir -p "$work"; else work=$(mktemp -d); trap 'rm -rf "$work"' EXIT; fi
for pass in 1 2; do
  length=(); [ "$duration" = 0 ] || length=(--duration "$duration")
  "$b/tools/sim/pceslam-sim" --scenario "$scenario" --profile "$profile" --seed "$pass" --world-seed 7 "${length[@]}" \
    --out "$work/pass$pass" --quiet > /dev/null
done
extra=(); run_extra=()
for s in ${MAP_CORRECTION_SET:-}; do extra+=(--set "pipeline.$s"); run_extra+=(--set "$s"); done
daemon() {  # PCAP MAP TUM [--set K=V]...
  local pcap=$1 map=$2 tum=$3; shift 3
  "$b/daemon/pceslamd" --set dds.interface=lo --set dds.domain_id=93 --set source.type=pcap --set source.pcap.path="$pcap" \
    --set source.pcap.rate=0 --set map.directory="$map" --set map.trajectory_tum="$tum" --set map.publish_tiles=false \
    --set pipeline.gps.fusion="$gps" "${extra[@]}" "$@" > "$tum.log" 2>&1
}
"$b/tools/run/pceslam-run" --input "pcap:$work/pass1/drive.pcap" --out "$work/run.tum" --out-final "$work/final.tum" \
  --set gps.fusion="$gps" "${run_extra[@]}" --quiet | grep -E '^loop_(candidates|closures)='
daemon "$work/pass1/drive.pcap" "$work/corrected" "$work/mapping.tum"
daemon "$work/pass1/drive.pcap" "$work/raw" "$work/raw.tum" --set map.correct_at_stop=false
daemon "$work/pass2/drive.pcap" "$work/corrected" "$work/localised.tum" --set map.mode=localize
daemon "$work/pass2/drive.pcap" "$work/raw" "$work/localised_raw.tum" --set map.mode=localize
sed -nE "s/.*map: moved to the back end's estimate \(([0-9]+) loop closures, [0-9]+ against the stored keyframes\): ([0-9]+) sweeps, ([0-9]+) points moved \(at most ([0-9.]+) m\), ([0-9]+) dropped.*, ([0-9]+) tiles written, ([0-9]+) left empty, in ([0-9.]+) s/correction_closures=\1\ncorrection_sweeps=\2\ncorrection_points_moved=\3\ncorrection_max_shift_m=\4\ncorrection_points_dropped=\5\ncorrection_tiles_written=\6\ncorrection_tiles_emptied=\7\ncorrection_s=\8/p" \
  "$work/mapping.tum.log"
# pceslamd's own final estimate (the one it moved the map to), from the map's corrections file: its
# closures are not pceslam-run's to the centimetre (the map thread's timing differs), nor is its graph.
python3 "$root/tools/bench/apply_corrections.py" "$work/corrected" "$work/mapping.tum" "$work/daemon_final.tum"
python3 "$root/tools/bench/map_frame_error.py" "$work/pass1/groundtruth.tum" "$work/mapping.tum" \
  "$work/pass1/groundtruth.tum" "$work/mapping.tum" "$work/pass1/groundtruth.tum" "$work/final.tum" \
  "$work/pass1/groundtruth.tum" "$work/daemon_final.tum" \
  "$work/pass2/groundtruth.tum" "$work/localised.tum" "$work/pass2/groundtruth.tum" "$work/localised_raw.tum"
"$b/tools/map/pceslam-map" info "$work/corrected" --quiet | grep -E '^(sweeps|correction_revision|tiles|points)='

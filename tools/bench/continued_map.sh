#!/usr/bin/env bash
# A map continued on a later day (issue 20; BENCHMARK "A map continued on a later day"): pceslamd
# maps the first FIRST seconds of a simulated drive, a second pass (its own noise and traffic)
# drives the whole of it continuing that map, once moving its new sweeps to its back end's estimate
# at the stop (tied to the first pass by closures against the keyframes stored with the map: the
# default) and once leaving them where the odometry put them (map.correct_at_stop=false), and a third
# pass is localised in each. Prints key=value lines: the map-frame RMSE against the truth of the
# second pass's odometry and of its back end's final estimate, of each localisation, and the
# closures from the log.
# usage: tools/bench/continued_map.sh [SCENARIO=demo] [PROFILE=real] [FIRST=30] [GPS=false]
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
b=${PCESLAM_BUILD:-$root/build}
scenario=${1:-demo}; profile=${2:-real}; first=${3:-30}; gps=${4:-false}
# CONTINUED_MAP_KEEP=DIR: the drives, maps, trajectories and logs are kept there.
if [ -n "${CONTINUED_MAP_KEEP:-}" ]; then work=$CONTINUED_MAP_KEEP; mkdir -p "$work"; else work=$(mktemp -d); trap 'rm -rf "$work"' EXIT; fi
for pass in 1 2 3; do
  length=(); [ "$pass" = 1 ] && length=(--duration "$first")
  "$b/tools/sim/pceslam-sim" --scenario "$scenario" --profile "$profile" --seed "$pass" --world-seed 7 "${length[@]}" \
    --out "$work/pass$pass" --quiet > /dev/null
done
daemon() {  # PCAP MAP TUM [--set K=V]...
  local pcap=$1 map=$2 tum=$3; shift 3
  "$b/daemon/pceslamd" --set dds.interface=lo --set dds.domain_id=93 --set source.type=pcap --set source.pcap.path="$pcap" \
    --set source.pcap.rate=0 --set map.directory="$map" --set map.trajectory_tum="$tum" --set map.publish_tiles=false \
    --set pipeline.gps.fusion="$gps" "$@" > "$tum.log" 2>&1
}
rm -rf "$work/first" "$work/moved" "$work/unmoved"
daemon "$work/pass1/drive.pcap" "$work/first" "$work/first.tum"
cp -a "$work/first" "$work/moved"; cp -a "$work/first" "$work/unmoved"
daemon "$work/pass2/drive.pcap" "$work/moved" "$work/continued.tum"
daemon "$work/pass2/drive.pcap" "$work/unmoved" "$work/continued_unmoved.tum" --set map.correct_at_stop=false
sed -nE 's/.*loops: ([0-9]+) candidates, ([0-9]+) closures, ([0-9]+) against the ([0-9]+) keyframes.*/loop_candidates=\1\nloop_closures=\2\nmap_closures=\3\nstored_keyframes=\4/p' "$work/continued.tum.log"
sed -nE "s/.*map: the new sweeps moved to the back end's estimate .*: ([0-9]+) sweeps, ([0-9]+) points moved \(at most ([0-9.]+) m\).*/correction_sweeps=\1\ncorrection_points_moved=\2\ncorrection_max_shift_m=\3/p" "$work/continued.tum.log"
daemon "$work/pass3/drive.pcap" "$work/moved" "$work/localised.tum" --set map.mode=localize
daemon "$work/pass3/drive.pcap" "$work/unmoved" "$work/localised_unmoved.tum" --set map.mode=localize
# The second pass's back end's final estimate, from the map's corrections file.
first_sweeps=$("$b/tools/map/pceslam-map" info "$work/first" --quiet | sed -n 's/^sweeps=//p')
python3 "$root/tools/bench/apply_corrections.py" "$work/moved" "$work/continued.tum" "$work/continued_final.tum" "$first_sweeps"
python3 "$root/tools/bench/map_frame_error.py" "$work/pass1/groundtruth.tum" "$work/first.tum" \
  "$work/pass1/groundtruth.tum" "$work/first.tum" \
  "$work/pass2/groundtruth.tum" "$work/continued.tum" "$work/pass2/groundtruth.tum" "$work/continued_final.tum" \
  "$work/pass3/groundtruth.tum" "$work/localised.tum" "$work/pass3/groundtruth.tum" "$work/localised_unmoved.tum"
"$b/tools/map/pceslam-map" info "$work/moved" --quiet | grep -E '^(sweeps|correction_revision|keyframes|keyframe_chunks|tiles|points)='

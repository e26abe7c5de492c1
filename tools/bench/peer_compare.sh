#!/usr/bin/env bash
# Same-run comparison with open-source odometry (issue 16): runs pceslam-run and the peer on the
# same inputs, one after the other, and prints key=value lines for each side: time per sweep
# (median, p99) and accuracy (pceslam-eval), or on the static capture the motion per sweep.
#
#   tools/bench/peer_compare.sh --peer kiss-icp=BINARY_OR_SRC [--sophus DIR] [--runs N]
#       [--work DIR] [--build DIR] [--ours PCESLAM_RUN] [--inputs "kitti00 kitti01 kitti04 kitti07 kitti10 demo veloview"]
#
# kiss-icp=BINARY: a kiss_icp_run that tools/bench/kiss_icp/build.sh made; kiss-icp=SRC: a
# KISS-ICP source tree or bare git snapshot, built first with build.sh (--sophus is passed on).
# --runs (default 2): the whole comparison that many times; ours and the peer alternate which
# goes first. --work (default /tmp/peer-compare): the demo drive, decoded sweeps, trajectories;
# the demo drive and the PCD sweeps are reused when present. --build: the project's build (its
# pceslam-run, -eval, -decode, -sim); --ours: another pceslam-run to compare instead.
#
# Time: ours is Odometry::process per sweep (pceslam-run --stats: total_ms - decode_ms), the
# peer's KissICP::RegisterFrame; neither counts reading its input. ours_total_* adds our decode
# (KITTI: the .bin read, rings, times and sort; pcap: packets to sweeps), as pceslam-run prints it.
# Not run by CI; the peer's source never enters this repository.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
build="$root/build" work="/tmp/peer-compare" runs=2 peer="" ours_bin="" sophus="${SOPHUS_SRC:-}"
inputs="kitti00 kitti01 kitti04 kitti07 kitti10 demo veloview"
shared="$root/../shared/data"

die() { echo "peer_compare: $*" >&2; exit 1; }
usage() { sed -n '6,8p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
while [[ $# -gt 0 ]]; do
  [[ $# -ge 2 ]] || usage
  case "$1" in
    --peer) [[ "$2" == kiss-icp=* ]] || die "--peer: only kiss-icp=BINARY_OR_SRC is known"; peer="${2#kiss-icp=}" ;;
    --sophus) sophus="$2" ;;
    --runs) runs="$2" ;;
    --work) work="$2" ;;
    --build) build="$2" ;;
    --ours) ours_bin="$2" ;;
    --inputs) inputs="$2" ;;
    *) usage ;;
  esac
  shift 2
done
[[ -n "$peer" ]] || usage
for t in run/pceslam-run eval/pceslam-eval decode/pceslam-decode sim/pceslam-sim; do
  [[ -x "$build/tools/$t" ]] || die "$build/tools/$t is missing: build the project first"
done
command -v python3 >/dev/null || die "missing Debian package python3 (for the statistics): apt-get install python3"
mkdir -p "$work" && work="$(cd "$work" && pwd)"
log() { echo "peer_compare: $*" >&2; }

if [[ ! -x "$peer" || -d "$peer" ]]; then
  log "building KISS-ICP from $peer"
  peer="$(bash "$root/tools/bench/kiss_icp/build.sh" "$peer" "$work/kiss-icp-build" ${sophus:+--sophus "$sophus"} | tail -n 1)"
fi
ours_bin="${ours_bin:-$build/tools/run/pceslam-run}" eval_bin="$build/tools/eval/pceslam-eval"
kitti="$shared/kitti-odometry-frames/sequences" calib="$shared/kitti-odometry-groundtruth/velo_to_cam_Tr.txt"

# Statistics in Python: percentiles as pceslam-run computes them (sorted value at round(q (n - 1))).
stat() {
  python3 - "$@" <<'EOF'
import csv, json, math, sys
def pct(v, q):
    v = sorted(v); last = len(v) - 1
    return v[int(min(max(q * last + 0.5, 0), last))] if v else 0.0
cmd, args = sys.argv[1], sys.argv[2:]
if cmd == "ours_ms":  # CSV -> ms file (process = total - decode), and the same with decode
    rows = list(csv.DictReader(open(args[0])))
    open(args[1], "w").write("".join("%.4f\n" % (float(r["total_ms"]) - float(r["decode_ms"])) for r in rows))
    open(args[2], "w").write("".join("%.4f\n" % float(r["total_ms"]) for r in rows))
elif cmd == "ms":  # prefix ms-files... -> prefix_median_ms, prefix_p99_ms over all of them
    v = [float(x) for f in args[1:] for x in open(f).read().split()]
    print("%s_median_ms=%.2f\n%s_p99_ms=%.2f\n%s_sweeps=%d" % (args[0], pct(v, 0.5), args[0], pct(v, 0.99), args[0], len(v)))
elif cmd == "stamps":  # pceslam-decode --json -> "index start_ns end_ns"
    for s in json.load(open(args[0]))["sweeps"]:
        print(s["index"], s["start_time"], s["end_time"])
elif cmd == "static":  # prefix TUM -> median motion per sweep (mm, deg), end displacement (mm, deg)
    P = [[float(x) for x in l.split()] for l in open(args[1]) if l.strip()]
    def rot(q):
        x, y, z, w = q
        return [[1 - 2*(y*y + z*z), 2*(x*y - z*w), 2*(x*z + y*w)], [2*(x*y + z*w), 1 - 2*(x*x + z*z), 2*(y*z - x*w)],
                [2*(x*z - y*w), 2*(y*z + x*w), 1 - 2*(x*x + y*y)]]
    def rel(a, b):  # translation (mm, in a's frame) and angle (deg) of a^-1 b
        R = rot(a[4:8]); d = [b[i] - a[i] for i in (1, 2, 3)]
        t = math.sqrt(sum(sum(R[r][c] * d[r] for r in range(3)) ** 2 for c in range(3)))
        dot = abs(sum(a[4 + i] * b[4 + i] for i in range(4)))
        return 1000 * t, math.degrees(2 * math.acos(min(1.0, dot)))
    steps = [rel(P[i - 1], P[i]) for i in range(1, len(P))]
    end = rel(P[0], P[-1])
    p = args[0]
    print("%s_step_median_mm=%.2f\n%s_step_median_deg=%.4f\n%s_step_max_mm=%.2f\n%s_end_mm=%.1f\n%s_end_deg=%.3f"
          % (p, pct([s[0] for s in steps], 0.5), p, pct([s[1] for s in steps], 0.5), p, max(s[0] for s in steps), p, end[0], p, end[1]))
elif cmd == "ratio":  # key a b -> key=a/b
    print("%s=%.2f" % (args[0], float(args[1]) / float(args[2])))
EOF
}
kv() { grep -E "^$2=" "$1" | head -n 1 | cut -d= -f2; }  # value of key $2 in key=value file $1

# The simulated demo drive and the static VeloView capture, each decoded once into PCD sweeps
# (pceslam-decode: the same assembler and defaults as pceslam-run's pcap: input).
prepare_capture() {  # name pcap
  local d="$work/$1"
  mkdir -p "$d"
  if [[ ! -f "$d/stamps.txt" ]]; then
    log "$1: decoding $2 into PCD sweeps"
    rm -rf "$d/pcd"
    "$build/tools/decode/pceslam-decode" "$2" --json --write-pcd "$d/pcd" > "$d/decode.json"
    stat stamps "$d/decode.json" > "$d/stamps.txt"
  fi
}
for in in $inputs; do
  case "$in" in
    demo)
      if [[ ! -f "$work/demo/sim/drive.pcap" ]]; then
        log "demo: simulating (pceslam-sim --scenario demo --seed 1)"
        "$build/tools/sim/pceslam-sim" --scenario demo --seed 1 --out "$work/demo/sim" > "$work/demo-sim.log"
      fi
      prepare_capture demo "$work/demo/sim/drive.pcap" ;;
    veloview) prepare_capture veloview "$shared/velodyne-veloview-testdata/vlp-16-test-90deg-1-50-frames.pcap" ;;
    kitti??) [[ -d "$kitti/${in#kitti}" ]] || die "no KITTI snippet $kitti/${in#kitti}" ;;
    *) die "unknown input $in" ;;
  esac
done

# One side on one input: trajectory, per-sweep ms files, key=value output; with /usr/bin/time
# (Debian package time) also the process's wall and CPU seconds, reading and all threads included.
run_side() {  # side input dir
  local side="$1" in="$2" d="$3" timer=()
  [[ -x /usr/bin/time ]] && timer=(/usr/bin/time -o "$d/$side.time" -f "%e %U %S")
  case "$side:$in" in
    ours:kitti*) "${timer[@]}" "$ours_bin" --input "kitti:$kitti/${in#kitti}" --kitti-poses "$d/ours.traj" --stats "$d/ours.csv" --quiet > "$d/ours.kv" ;;
    peer:kitti*) "${timer[@]}" "$peer" --kitti "$kitti/${in#kitti}" --kitti-poses "$d/peer.traj" --times "$d/peer.ms" --quiet > "$d/peer.kv" 2> "$d/peer.err" ;;
    ours:*) "${timer[@]}" "$ours_bin" --input "pcap:$(pcap_of "$in")" --out "$d/ours.traj" --stats "$d/ours.csv" > "$d/ours.kv" ;;
    peer:*) "${timer[@]}" "$peer" --pcd "$work/$in/pcd" --stamps "$work/$in/stamps.txt" --out "$d/peer.traj" --times "$d/peer.ms" > "$d/peer.kv" ;;
  esac
  [[ "$side" == ours ]] && stat ours_ms "$d/ours.csv" "$d/ours.ms" "$d/ours_total.ms"
  return 0
}
cpu() {  # side dir prefix: wall and CPU seconds of the whole process
  [[ -f "$2/$1.time" ]] || return 0
  read -r wall user sys < "$2/$1.time"
  echo "${3}_process_wall_s=$wall"
  echo "${3}_process_cpu_s=$(python3 -c "print('%.2f' % ($user + $sys))")"
}
pcap_of() { [[ "$1" == demo ]] && echo "$work/demo/sim/drive.pcap" || echo "$shared/velodyne-veloview-testdata/vlp-16-test-90deg-1-50-frames.pcap"; }

# Accuracy of one side: ATE (KITTI, demo) or motion while standing still (veloview).
accuracy() {  # side input dir prefix
  local side="$1" in="$2" d="$3" p="$4"
  case "$in" in
    kitti*)
      "$eval_bin" "$d/$side.traj" "$kitti/${in#kitti}/poses_gt_first10.txt" --kitti-calib "$calib" --kitti-seq "${in#kitti}" > "$d/$side.eval"
      echo "${p}_ate_m=$(kv "$d/$side.eval" ate_rmse_m)" ;;
    demo)
      "$eval_bin" "$d/$side.traj" "$work/demo/sim/groundtruth.tum" > "$d/$side.eval"
      echo "${p}_ate_m=$(kv "$d/$side.eval" ate_rmse_m)"
      echo "${p}_kitti_trans_pct=$(kv "$d/$side.eval" kitti_trans_pct)" ;;
    veloview) stat static "$p" "$d/$side.traj" ;;
  esac
}

echo "ours=$ours_bin"
echo "peer=$peer"
echo "date=$(date -u +%Y-%m-%dT%H:%M:%SZ)"
echo "machine=$(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')"
[[ " $inputs " == *" kitti00 "* ]] && echo "kitti00_note=ground truth frames 0-13 are a constant-velocity fill: not an accuracy reference"
for ((r = 1; r <= runs; ++r)); do
  order="ours peer"
  (( r % 2 == 0 )) && order="peer ours"
  echo "run${r}_order=${order// //}"
  echo "run${r}_loadavg_start=$(cut -d' ' -f1-3 /proc/loadavg)"  # the machine is shared: how busy it was
  for in in $inputs; do
    d="$work/run$r/$in"
    mkdir -p "$d"
    for side in $order; do
      log "run $r/$runs: $in: $side"
      run_side "$side" "$in" "$d"
    done
    for side in ours peer; do
      p="run${r}_${in}_${side}"
      stat ms "$p" "$d/$side.ms"
      [[ "$side" == ours ]] && stat ms "${p}_total" "$d/ours_total.ms" | grep -v _sweeps
      accuracy "$side" "$in" "$d" "$p"
      cpu "$side" "$d" "$p"
    done | tee "$d/summary.kv"
    stat ratio "run${r}_${in}_ratio_median" "$(kv "$d/summary.kv" "run${r}_${in}_ours_median_ms")" "$(kv "$d/summary.kv" "run${r}_${in}_peer_median_ms")"
    stat ratio "run${r}_${in}_ratio_p99" "$(kv "$d/summary.kv" "run${r}_${in}_ours_p99_ms")" "$(kv "$d/summary.kv" "run${r}_${in}_peer_p99_ms")"
  done
  # The KITTI snippets pooled (50 scans for the five), as BENCHMARK.md's KITTI table pools them.
  ko=() kp=()
  for in in $inputs; do
    [[ "$in" == kitti* ]] && ko+=("$work/run$r/$in/ours.ms") && kp+=("$work/run$r/$in/peer.ms")
  done
  if (( ${#ko[@]} > 1 )); then
    { stat ms "run${r}_kitti_all_ours" "${ko[@]}"; stat ms "run${r}_kitti_all_peer" "${kp[@]}"; } | tee "$work/run$r/kitti_all.kv"
    stat ratio "run${r}_kitti_all_ratio_median" "$(kv "$work/run$r/kitti_all.kv" "run${r}_kitti_all_ours_median_ms")" "$(kv "$work/run$r/kitti_all.kv" "run${r}_kitti_all_peer_median_ms")"
    stat ratio "run${r}_kitti_all_ratio_p99" "$(kv "$work/run$r/kitti_all.kv" "run${r}_kitti_all_ours_p99_ms")" "$(kv "$work/run$r/kitti_all.kv" "run${r}_kitti_all_peer_p99_ms")"
  fi
  echo "run${r}_loadavg_end=$(cut -d' ' -f1-3 /proc/loadavg)"
done

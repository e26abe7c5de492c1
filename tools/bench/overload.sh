#!/usr/bin/env bash
# Overload drill: pceslamd on loopback gets a simulated drive's first SPLIT seconds at RATE times
# the sensor rate (more than the pipeline can take), then the rest at 1x; prints key=value lines
# with the ATE of the whole drive and of the part after the overload (aligned on its own), the
# highest z, the drops and the daemon's memory (VmRSS sampled every 0.5 s: its peak during the
# overload, at the end of it and at the end of the drive). Makes the drive with pceslam-sim when
# DRIVE has none.
# usage: tools/bench/overload.sh DRIVE_DIR [RATE=30] [WAITING=1] [SPLIT=60]
#        (WAITING: pceslamd's source.udp.max_waiting_sweeps)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
b=${PCESLAM_BUILD:-$root/build}
drive=${1:?usage: overload.sh DRIVE_DIR [RATE] [WAITING] [SPLIT]}
rate=${2:-30}; waiting=${3:-1}; split=${4:-60}
[ -f "$drive/drive.pcap" ] || "$b/tools/sim/pceslam-sim" --scenario urban-loop --profile ideal --seed 1 --out "$drive" --quiet
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
keep=${OVERLOAD_KEEP:-}  # a directory: the estimate and the daemon's log are copied there
python3 - "$drive/drive.pcap" "$split" "$work/a.pcap" "$work/b.pcap" <<'PY'
import struct, sys
src, t_split, a, b = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
d = open(src, 'rb').read()
nano = struct.unpack('<I', d[:4])[0] == 0xa1b23c4d
fa, fb = open(a, 'wb'), open(b, 'wb')
fa.write(d[:24]); fb.write(d[:24])
at, t0 = 24, None
while at + 16 <= len(d):
    s, u, incl, _ = struct.unpack('<IIII', d[at:at + 16])
    t = s + u * (1e-9 if nano else 1e-6)
    t0 = t if t0 is None else t0
    (fa if t - t0 < t_split else fb).write(d[at:at + 16 + incl])
    at += 16 + incl
PY
"$b/daemon/pceslamd" --set source.udp.bind=127.0.0.1 --set source.udp.data_port=23681 --set source.udp.position_port=23682 \
  --set dds.interface=lo --set dds.domain_id=91 --set map.trajectory_tum="$work/est.tum" \
  --set source.udp.max_waiting_sweeps="$waiting" ${OVERLOAD_SET:+--set "$OVERLOAD_SET"} > "$work/pceslamd.log" 2>&1 &
pid=$!
# VmRSS in MB every 0.5 s, with the phase it was taken in (the phase file is written below).
echo start > "$work/phase"
( while kill -0 $pid 2>/dev/null; do
    kb=$(awk '/^VmRSS:/{print $2}' /proc/$pid/status 2>/dev/null || true)
    [ -n "$kb" ] && echo "$(cat "$work/phase") $kb" >> "$work/rss"
    sleep 0.5
  done ) &
sampler=$!
sleep 3
send() { "$b/tools/replay/pceslam-replay" "$1" --to 127.0.0.1 --data-port 23681 --position-port 23682 --rate "$2" >/dev/null; }
echo overload > "$work/phase"
send "$work/a.pcap" "$rate"
echo normal > "$work/phase"
send "$work/b.pcap" 1
sleep 2
kill -TERM $pid; wait $pid || true
wait $sampler || true
t0=$(awk '!/^#/{print $1; exit}' "$drive/groundtruth.tum")
awk -v t0="$t0" -v s="$split" '$1 >= t0 + s' "$work/est.tum" > "$work/after.tum"
echo "rate=$rate"; echo "max_waiting_sweeps=$waiting"; echo "poses=$(wc -l < "$work/est.tum")"
echo "ate_whole_m=$("$b/tools/eval/pceslam-eval" "$work/est.tum" "$drive/groundtruth.tum" | sed -n 's/^ate_rmse_m=//p')"
echo "ate_after_m=$("$b/tools/eval/pceslam-eval" "$work/after.tum" "$drive/groundtruth.tum" | sed -n 's/^ate_rmse_m=//p')"
echo "z_max_m=$(awk 'BEGIN{m=-1e9}{if($4>m)m=$4}END{print m}' "$work/est.tum")"
rss() { awk -v p="$1" -v what="$2" '$1 == p {n++; v[n] = $2; if ($2 > m) m = $2}
  END {x = what == "max" ? m : what == "first" ? v[1] : v[n]; printf "%.1f", x / 1024}' "$work/rss"; }
echo "rss_before_mb=$(rss start last)"; echo "rss_overload_max_mb=$(rss overload max)"
echo "rss_overload_end_mb=$(rss overload last)"; echo "rss_end_mb=$(rss normal last)"; echo "rss_after_max_mb=$(rss normal max)"
echo "drops=$(grep -o 'stopped: .*' "$work/pceslamd.log" | grep -o 'drops [^ ]*' | cut -c7- | sed 's/,$//')"
[ -n "$keep" ] && mkdir -p "$keep" && cp "$work/est.tum" "$work/pceslamd.log" "$keep/"
exit 0

#!/usr/bin/env python3
# apply_corrections.py MAP_DIR MAPPING_TUM OUT_TUM (BENCHMARK "Localisation in the loop-closed map"):
# pceslamd's own final estimate of the sweeps of a map it began and moved at its stop: each pose of
# MAPPING_TUM (map.trajectory_tum, one pose per sweep, numbered from 0) taken by the correction
# the map's corrections file holds for that sweep (the one the index names), written as TUM.
# FIRST_SWEEP: the number of MAPPING_TUM's first sweep (a run that continued a map numbers on
# from the sweeps stored before it: pceslam-map info's sweeps= before that run).
import sys, struct, re, os
if len(sys.argv) not in (4, 5): sys.exit("usage: apply_corrections.py MAP_DIR MAPPING_TUM OUT_TUM [FIRST_SWEEP=0]")
first_sweep = int(sys.argv[4]) if len(sys.argv) == 5 else 0
index = open(os.path.join(sys.argv[1], "index.txt")).read()
m = re.search(r"^correction \d+ (\S+) ", index, re.M)
if not m: sys.exit(sys.argv[1] + ": never moved (no correction line)")
b = open(os.path.join(sys.argv[1], m.group(1)), "rb").read()
h = b.index(b"\n") + 1
first, count = [int(x) for x in b[:h].split()[2:4]]
def qmul(a, c):  # (w, x, y, z)
    w1, x1, y1, z1 = a; w2, x2, y2, z2 = c
    return (w1*w2 - x1*x2 - y1*y2 - z1*z2, w1*x2 + x1*w2 + y1*z2 - z1*y2, w1*y2 - x1*z2 + y1*w2 + z1*x2, w1*z2 + x1*y2 - y1*x2 + z1*w2)
def rotate(q, v):
    w, x, y, z = qmul(qmul(q, (0.0, *v)), (q[0], -q[1], -q[2], -q[3])); return (x, y, z)
with open(sys.argv[3], "w") as out:
    for n, line in enumerate(l for l in open(sys.argv[2]) if l.strip() and not l.startswith("#")):
        s = first_sweep + n
        if s < first or s - first >= count: continue
        t, x, y, z, qx, qy, qz, qw = (float(v) for v in line.split())
        c = struct.unpack_from("<7d", b, h + 56 * (s - first))
        qc = c[3:7]
        p = rotate(qc, (x, y, z)); p = (p[0] + c[0], p[1] + c[1], p[2] + c[2])
        q = qmul(qc, (qw, qx, qy, qz))
        out.write("%.9f %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n" % (t, *p, q[1], q[2], q[3], q[0]))

#!/usr/bin/env python3
"""What a trajectory's height error is made of (issue 20): a tilt, and a cone.

A loop closure measures the relative pose of two passes of one place. An error that is a
function of the place alone is the same at both passes, and no closure can see it. Two such
errors matter here:
  * a rigid tilt of the whole trajectory about its start (the odometry's first seconds pitched
    it, or the map's up is off): height error a x + b y + c, a plane;
  * the cone of a systematic tilt per metre (the lasers' common elevation error: every
    registration tilts about the axis across its travel, so the tilt reached at p is
    rate * (z x (p - p0)) whatever the path): height error -rate |p - p0|^2 / 2.
This script places the estimate on the reference by their first poses (no fit), then fits the
height error by the plane, and by the plane and the cone, and prints what each leaves.

    height_error.py EST.tum REF.tum

EST: pceslam-run --out or --out-final (the first sweep's frame); REF: the simulator's
groundtruth.tum. Prints key=value lines: height_rms_m (placed by the first poses),
plane_rms_m, plane_cone_rms_m, tilt_deg (the plane's slope), cone_rate_deg_per_100m.
"""
import bisect
import math
import sys


def read_tum(path):
    stamps, poses = [], []
    with open(path) as f:
        for line in f:
            if line.startswith('#') or not line.strip():
                continue
            v = [float(x) for x in line.split()]
            if len(v) < 8:
                continue
            stamps.append(v[0])
            poses.append((v[1:4], v[4:8]))
    return stamps, poses


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def rotate(q, v):
    conj = (-q[0], -q[1], -q[2], q[3])
    return qmul(qmul(q, (v[0], v[1], v[2], 0.0)), conj)[:3]


def nearest(stamps, poses, t):
    i = min(bisect.bisect_left(stamps, t), len(stamps) - 1)
    if i > 0 and abs(stamps[i - 1] - t) < abs(stamps[i] - t):
        i -= 1
    return poses[i]


def least_squares(rows, features):
    """Coefficients of sum c_i f_i(x, y) fitted to e, and the RMS left."""
    n = len(features(0.0, 0.0))
    a = [[0.0] * (n + 1) for _ in range(n)]
    for x, y, e in rows:
        f = features(x, y)
        for i in range(n):
            a[i][n] += f[i] * e
            for j in range(n):
                a[i][j] += f[i] * f[j]
    for i in range(n):  # Gauss-Jordan with partial pivoting
        p = max(range(i, n), key=lambda k: abs(a[k][i]))
        a[i], a[p] = a[p], a[i]
        for k in range(n):
            if k != i:
                m = a[k][i] / a[i][i]
                a[k] = [u - m * w for u, w in zip(a[k], a[i])]
    c = [a[i][n] / a[i][i] for i in range(n)]
    left = sum((e - sum(ci * fi for ci, fi in zip(c, features(x, y)))) ** 2 for x, y, e in rows)
    return c, math.sqrt(left / len(rows))


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    est_t, est = read_tum(sys.argv[1])
    ref_t, ref = read_tum(sys.argv[2])
    if not est or not ref:
        sys.exit('height_error.py: no poses read')
    e0 = est[0]
    g0 = nearest(ref_t, ref, est_t[0])
    e0_inv = (-e0[1][0], -e0[1][1], -e0[1][2], e0[1][3])
    rows = []
    for t, (p, _) in zip(est_t, est):
        local = rotate(e0_inv, [p[k] - e0[0][k] for k in range(3)])
        placed = [w + g for w, g in zip(rotate(g0[1], local), g0[0])]
        r = nearest(ref_t, ref, t)[0]
        rows.append((r[0] - g0[0][0], r[1] - g0[0][1], placed[2] - r[2]))
    height = math.sqrt(sum(e * e for _, _, e in rows) / len(rows))
    plane, plane_rms = least_squares(rows, lambda x, y: (x, y, 1.0))
    cone, cone_rms = least_squares(rows, lambda x, y: (x, y, 1.0, x * x + y * y))
    print(f'poses={len(rows)}')
    print(f'height_rms_m={height:.3f}')
    print(f'plane_rms_m={plane_rms:.3f}')
    print(f'plane_cone_rms_m={cone_rms:.3f}')
    print(f'tilt_deg={math.degrees(math.atan(math.hypot(plane[0], plane[1]))):.3f}')
    print(f'cone_rate_deg_per_100m={math.degrees(-2.0 * cone[3]) * 100.0:.3f}')


if __name__ == '__main__':
    main()

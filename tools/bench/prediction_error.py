#!/usr/bin/env python3
"""How good is the motion ICP starts from? (issue 16: sweep-to-sweep against constant velocity)

    prediction_error.py sim STATS.csv GROUNDTRUTH.tum [--est EST.tum] [--gap-after-s 0.3]
    prediction_error.py static STATS.csv EST.tum

`sim`: per sweep, the prediction (stats.csv pred_tx..pred_rz, the motion ICP started from,
sweep end frame in the previous sweep's end frame) against the true motion
inverse(T_gt(previous end)) * T_gt(this end), interpolated in groundtruth.tum. Prints the
error (translation cm, rotation deg) median / p90 / p99 overall and split by condition:
  turn    the true yaw rate above 10 deg/s (a corner at city speed turns 15-30 deg/s)
  speed   the true speed changed by more than 1 m/s^2 from the previous sweep (braking,
          pulling away; the simulator's cars use up to about 2 m/s^2)
  gap     the first sweep after a hole in the data (a sweep interval above 1.5 nominal)
With --est (the run's trajectory), the same for the constant-velocity baseline computed from
it: the last estimated motion scaled by the elapsed time (what constant velocity does once it
scales by time after a gap), so one run with sweep-to-sweep on gives both columns; and for the
estimated motion itself (ICP's result over the same interval: what a prediction can hope for).
Also ICP iterations and map searches (icp_searched_points) per sweep, median and p99.

`static`: the sensor stands still, so every motion is an error: the estimated motion per sweep
(EST.tum consecutive poses) and the prediction per sweep (stats.csv), median / p90 / max, and
the whole-capture displacement (last pose against the first).

Captures with lost data come from `pceslam-bench lossy IN OUT --loss window:1/20@10` (and burst,
random, silence).

Pure Python (no numpy): the project's machines do not all have it.
"""
import argparse
import bisect
import csv
import math
import sys

# ---------------------------------------------------------------- small SE(3) helpers
# A pose is (R, t): R a 3x3 list of rows, t a 3-list.


def q_to_r(qx, qy, qz, qw):
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    x, y, z, w = qx / n, qy / n, qz / n, qw / n
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


def rotvec_to_r(w):
    a = math.sqrt(sum(c * c for c in w))
    if a < 1e-15:
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    k = [c / a for c in w]
    s, c = math.sin(a / 2), math.cos(a / 2)
    return q_to_r(k[0] * s, k[1] * s, k[2] * s, c)


def r_to_rotvec(r):
    cos_a = max(-1.0, min(1.0, (r[0][0] + r[1][1] + r[2][2] - 1) / 2))
    a = math.acos(cos_a)
    v = [r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]]
    s = math.sqrt(sum(c * c for c in v))
    if s < 1e-12:
        return [0.0, 0.0, 0.0] if a < 1.0 else [a, 0.0, 0.0]  # 180 degrees: axis irrelevant here
    return [c / s * a for c in v]


def mat_mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def mat_vec(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def compose(p, q):
    return mat_mul(p[0], q[0]), [x + y for x, y in zip(mat_vec(p[0], q[1]), p[1])]


def inverse(p):
    rt = transpose(p[0])
    return rt, [-x for x in mat_vec(rt, p[1])]


def angle_deg(r):
    return math.degrees(math.sqrt(sum(c * c for c in r_to_rotvec(r))))


def norm(v):
    return math.sqrt(sum(c * c for c in v))


def scale_motion(m, s):
    """The motion a fraction s along m (rotation vector and translation scaled), as the pipeline's."""
    return rotvec_to_r([s * c for c in r_to_rotvec(m[0])]), [s * c for c in m[1]]


def error(pred, true):
    """Translation (cm) and rotation (deg) of inverse(true) * pred."""
    d = compose(inverse(true), pred)
    return 100.0 * norm(d[1]), angle_deg(d[0])

# ---------------------------------------------------------------- trajectories


class Trajectory:
    """A TUM trajectory, interpolated linearly in translation and by slerp in rotation."""

    def __init__(self, path):
        rows = []
        with open(path) as f:
            for line in f:
                v = line.split()
                if len(v) != 8 or line.startswith('#'):
                    continue
                rows.append([float(x) for x in v])
        rows.sort(key=lambda r: r[0])
        self.t = [r[0] for r in rows]
        self.rows = rows

    def at(self, t):
        i = bisect.bisect_left(self.t, t)
        if i <= 0 or i >= len(self.t):
            i = min(max(i, 1), len(self.t) - 1)
        a, b = self.rows[i - 1], self.rows[i]
        u = 0.0 if b[0] == a[0] else (t - a[0]) / (b[0] - a[0])
        pos = [a[1 + k] + u * (b[1 + k] - a[1 + k]) for k in range(3)]
        qa, qb = a[4:8], b[4:8]
        dot = sum(x * y for x, y in zip(qa, qb))
        if dot < 0:
            qb, dot = [-x for x in qb], -dot
        if dot > 0.9995:
            q = [x + u * (y - x) for x, y in zip(qa, qb)]
        else:
            th = math.acos(dot)
            sa, sb = math.sin((1 - u) * th) / math.sin(th), math.sin(u * th) / math.sin(th)
            q = [sa * x + sb * y for x, y in zip(qa, qb)]
        return q_to_r(*q), pos


def read_stats(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def prediction_of(row):
    w = [float(row[k]) for k in ('pred_rx', 'pred_ry', 'pred_rz')]
    t = [float(row[k]) for k in ('pred_tx', 'pred_ty', 'pred_tz')]
    return rotvec_to_r(w), t

# ---------------------------------------------------------------- statistics


def pct(values, p):
    if not values:
        return float('nan')
    v = sorted(values)
    return v[min(len(v) - 1, int(round(p / 100.0 * (len(v) - 1))))]


def summary(name, errs):
    """errs: list of (cm, deg)."""
    cm, deg = [e[0] for e in errs], [e[1] for e in errs]
    return (f"{name:<22} n={len(errs):<5} cm median={pct(cm, 50):7.3f} p90={pct(cm, 90):7.3f} p99={pct(cm, 99):7.3f}"
            f"   deg median={pct(deg, 50):7.4f} p90={pct(deg, 90):7.4f} p99={pct(deg, 99):7.4f}")


TURN_DEG_PER_S = 10.0     # yaw rate that makes a sweep a turn
SPEED_CHANGE_MPS2 = 1.0   # speed change per second that makes a sweep braking or accelerating
GAP_FACTOR = 1.5          # a sweep interval above this many nominal ones follows a hole in the data


def simulated(args):
    stats = read_stats(args.stats)
    gt = Trajectory(args.groundtruth)
    est = Trajectory(args.est) if args.est else None
    stamps = [int(r['stamp_ns']) * 1e-9 for r in stats]
    intervals = sorted(b - a for a, b in zip(stamps, stamps[1:]))
    nominal = intervals[len(intervals) // 2]
    groups = {k: {'pred': [], 'cv': [], 'est': []} for k in ('overall', 'turn', 'speed', 'gap', 'steady')}
    prev_speed = None
    for i in range(1, len(stats)):
        t0, t1 = stamps[i - 1], stamps[i]
        dt = t1 - t0
        true = compose(inverse(gt.at(t0)), gt.at(t1))
        speed = norm(true[1]) / dt
        yaw_rate = abs(math.degrees(r_to_rotvec(true[0])[2])) / dt
        gap = dt > GAP_FACTOR * nominal
        accel = None if prev_speed is None or gap else abs(speed - prev_speed) / dt
        prev_speed = speed
        if i < 3:
            continue  # the first sweeps: no map yet, no velocity yet
        e_pred = error(prediction_of(stats[i]), true)
        e_cv = e_est = None
        if est:
            e_est = error(compose(inverse(est.at(t0)), est.at(t1)), true)
            # The last estimated motion (over the interval before t0), scaled by elapsed time.
            tm = stamps[i - 2]
            last = compose(inverse(est.at(tm)), est.at(t0))
            e_cv = error(scale_motion(last, dt / (t0 - tm)), true)
        keys = ['overall']
        if gap:
            keys.append('gap')
        else:
            if yaw_rate > TURN_DEG_PER_S:
                keys.append('turn')
            if accel is not None and accel > SPEED_CHANGE_MPS2:
                keys.append('speed')
            if len(keys) == 1:
                keys.append('steady')
        for k in keys:
            groups[k]['pred'].append(e_pred)
            if e_cv:
                groups[k]['cv'].append(e_cv)
                groups[k]['est'].append(e_est)
    print(f"# nominal sweep interval {nominal * 1e3:.2f} ms; turn: yaw rate > {TURN_DEG_PER_S} deg/s; "
          f"speed: |dv/dt| > {SPEED_CHANGE_MPS2} m/s^2; gap: interval > {GAP_FACTOR} nominal")
    for k, g in groups.items():
        print(summary('prediction ' + k, g['pred']))
        if est:
            print(summary('cv(est,scaled) ' + k, g['cv']))
            print(summary('estimate ' + k, g['est']))
    icp_stats(stats)


def icp_stats(stats):
    it = [float(r['icp_iterations']) for r in stats[2:]]
    sp = [float(r['icp_searched_points']) for r in stats[2:]]
    print(f"icp_iterations median={pct(it, 50):.0f} p90={pct(it, 90):.0f} p99={pct(it, 99):.0f} mean={sum(it) / max(1, len(it)):.2f}")
    print(f"icp_searched_points median={pct(sp, 50):.0f} p90={pct(sp, 90):.0f} p99={pct(sp, 99):.0f} mean={sum(sp) / max(1, len(sp)):.0f}")


def static(args):
    stats = read_stats(args.stats)
    est = Trajectory(args.est)
    poses = [(r[1:4], q_to_r(*r[4:8])) for r in est.rows]
    moves = []
    for (ta, ra), (tb, rb) in zip(poses, poses[1:]):
        d = compose(inverse((ra, ta)), (rb, tb))
        moves.append((1000.0 * norm(d[1]), angle_deg(d[0])))
    preds = [prediction_of(r) for r in stats[1:]]
    pm = [(1000.0 * norm(p[1]), angle_deg(p[0])) for p in preds]
    for name, v in (('motion per sweep', moves), ('prediction per sweep', pm)):
        mm, deg = [x[0] for x in v], [x[1] for x in v]
        print(f"{name:<22} n={len(v)} mm median={pct(mm, 50):.3f} p90={pct(mm, 90):.3f} max={max(mm):.3f}"
              f"   deg median={pct(deg, 50):.4f} p90={pct(deg, 90):.4f} max={max(deg):.4f}")
    d = compose(inverse((poses[0][1], poses[0][0])), (poses[-1][1], poses[-1][0]))
    print(f"end displacement {1000.0 * norm(d[1]):.3f} mm {angle_deg(d[0]):.4f} deg")
    icp_stats(stats)

# ---------------------------------------------------------------- pcap editing


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest='cmd', required=True)
    s = sub.add_parser('sim')
    s.add_argument('stats')
    s.add_argument('groundtruth')
    s.add_argument('--est')
    s.set_defaults(run=simulated)
    s = sub.add_parser('static')
    s.add_argument('stats')
    s.add_argument('est')
    s.set_defaults(run=static)
    args = ap.parse_args()
    args.run(args)


if __name__ == '__main__':
    main()

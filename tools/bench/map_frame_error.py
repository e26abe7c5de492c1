#!/usr/bin/env python3
# map_frame_error.py MAP_GT MAP_EST [GT EST]... (BENCHMARK "Localisation in the loop-closed map"):
# the RMSE (3-D and horizontal) and the worst error of each EST against its GT in the map frame,
# without any alignment. The map frame is the mapping pass's sensor at its first pose: MAP_GT is
# that pass's truth (pceslam-sim's groundtruth.tum), MAP_EST its estimate (whose first pose is the
# map frame's origin). Prints key=value lines, keys named after each EST file.
import sys, math, bisect, os
def tum(p): return [[float(x) for x in l.split()] for l in open(p) if l.strip() and not l.startswith('#')]
def quat_R(q):
    x,y,z,w=q
    return [[1-2*(y*y+z*z),2*(x*y-z*w),2*(x*z+y*w)],[2*(x*y+z*w),1-2*(x*x+z*z),2*(y*z-x*w)],[2*(x*z-y*w),2*(y*z+x*w),1-2*(x*x+y*y)]]
def interp(gt, ts, t):
    k=bisect.bisect_left(ts,t)
    if k<=0 or k>=len(gt): return None
    a=(t-gt[k-1][0])/(gt[k][0]-gt[k-1][0])
    return [(1-a)*gt[k-1][i]+a*gt[k][i] for i in (1,2,3)], gt[k-1][4:8]
if len(sys.argv) < 5 or len(sys.argv) % 2 == 0: sys.exit("usage: map_frame_error.py MAP_GT MAP_EST GT EST [GT EST]...")
mgt=tum(sys.argv[1]); mts=[r[0] for r in mgt]
first=interp(mgt,mts,tum(sys.argv[2])[0][0])
if first is None: sys.exit(sys.argv[2] + ": its first pose is outside " + sys.argv[1])
p0,q0=first; R0=quat_R(q0)
def to_map(p): d=[p[k]-p0[k] for k in range(3)]; return [sum(R0[k][i]*d[k] for k in range(3)) for i in range(3)]
for gtp,estp in zip(sys.argv[3::2],sys.argv[4::2]):
    gt=tum(gtp); ts=[r[0] for r in gt]; e=[]; eh=[]
    for r in tum(estp):
        g=interp(gt,ts,r[0])
        if g is None: continue
        m=to_map(g[0]); d=[r[1+k]-m[k] for k in range(3)]
        e.append(math.sqrt(sum(x*x for x in d))); eh.append(math.hypot(d[0],d[1]))
    name=os.path.splitext(os.path.basename(estp))[0].replace('-','_')
    rms=lambda v: math.sqrt(sum(x*x for x in v)/len(v))
    print(f"{name}_rmse_m={rms(e):.4f}\n{name}_horizontal_rmse_m={rms(eh):.4f}\n{name}_worst_m={max(e):.3f}\n{name}_poses={len(e)}")

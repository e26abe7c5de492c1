#!/usr/bin/env python3
# gps_outage.py DRIVE_DIR RUN_DIR T_IN T_OUT (BENCHMARK "GPS fusion", the tunnel): error growth through a
# GPS outage from T_IN to T_OUT seconds after the first pose, of the odometry (relative to its pose at the
# entry), of the final estimate and of the live poses (absolute, ENU), and the largest step of the live
# and final poses beyond the truth's. DRIVE_DIR: pceslam-sim's output (groundtruth.tum, the ENU frame at
# its gps.origin_*); RUN_DIR: o.tum (--out), e.tum (--out-enu) and l.tum (--out-live-enu) of pceslam-run
# with --enu-origin at that origin.
import sys, math, bisect
def tum(p): return [[float(x) for x in l.split()] for l in open(p) if l.strip() and not l.startswith('#')]
def quat_R(q):
    x,y,z,w=q
    return [[1-2*(y*y+z*z),2*(x*y-z*w),2*(x*z+y*w)],[2*(x*y+z*w),1-2*(x*x+z*z),2*(y*z-x*w)],[2*(x*z-y*w),2*(y*z+x*w),1-2*(x*x+y*y)]]
def rel(a,b):  # position of b in a's frame
    R=quat_R(a[4:8]); d=[b[i]-a[i] for i in (1,2,3)]
    return [sum(R[j][i]*d[j] for j in range(3)) for i in range(3)]
D,O,tin,tout=sys.argv[1],sys.argv[2],float(sys.argv[3]),float(sys.argv[4])
gt=tum(D+'/groundtruth.tum'); ts=[r[0] for r in gt]; t0=gt[0][0]
def at(t):
    k=bisect.bisect_left(ts,t); k=min(max(k,1),len(gt)-1)
    a=(t-gt[k-1][0])/(gt[k][0]-gt[k-1][0]); return [t]+[(1-a)*gt[k-1][i]+a*gt[k][i] for i in range(1,8)]
def near(tr,t):
    k=bisect.bisect_left([r[0] for r in tr],t); return tr[min(k,len(tr)-1)]
o=tum(O+'/o.tum'); l=tum(O+'/l.tum'); e=tum(O+'/e.tum')
def err(p): g=at(p[0]); return [p[i]-g[i] for i in (1,2,3)]
def growth_abs(tr):
    a=near(tr,t0+tin); b=near(tr,t0+tout); ea=err(a); eb=err(b)
    return math.dist(ea,eb), math.hypot(*err(a)[:2]), math.hypot(*err(b)[:2])
def growth_odo():
    a=near(o,t0+tin); b=near(o,t0+tout); ga=at(a[0]); gb=at(b[0])
    return math.dist(rel(a,b),rel(ga,gb))
print('odometry growth over the outage (relative, m): %.2f'%growth_odo())
for name,tr in (('live',l),('final',e)):
    g,ea,eb=growth_abs(tr)
    print('%s: error change over the outage %.2f m (horizontal error at entry %.2f, at exit %.2f)'%(name,g,ea,eb))
# largest step error of the live poses
worst=(0,0)
for p,q in zip(l,l[1:]):
    s=math.dist(p[1:4],q[1:4]); gp=at(p[0]); gq=at(q[0]); st=math.dist(gp[1:4],gq[1:4])
    if abs(s-st)>worst[0]: worst=(abs(s-st),q[0]-t0)
print('live: largest step beyond the truth\'s %.3f m at t=%.1f s'%worst)
# after GPS returns: the live pose's horizontal error over time
for t in range(int(tout)-4,int(tout)+16,2):
    p=near(l,t0+t); print(' t=%d live horizontal error %.2f'%(t,math.hypot(*err(p)[:2])))
worst=(0,0)
for p,q in zip(e,e[1:]):
    s=math.dist(p[1:4],q[1:4]); gp=at(p[0]); gq=at(q[0]); st=math.dist(gp[1:4],gq[1:4])
    if abs(s-st)>worst[0]: worst=(abs(s-st),q[0]-t0)
print('final: largest step beyond the truth\'s %.3f m at t=%.1f s'%worst)

#!/usr/bin/env python3
# georeference_error.py DRIVE RUN (BENCHMARK "GPS fusion"): how far the map frame's georeference is from
# the truth (the first true sensor pose is the map frame's origin): the pose graph's, as pceslam-run prints
# it (map_georeference= in RUN/run.txt), and a 2-D rigid fit of the odometry (RUN/o.tum) to the fixes
# (RUN/g.tum, --out-gps), as GeoFit does without its outlier pass. The simulator's default ENU origin.
import sys, math, bisect
D,O=sys.argv[1],sys.argv[2]
def tum(p): return [[float(x) for x in l.split()] for l in open(p) if l.strip() and not l.startswith('#')]
gt=tum(D+'/groundtruth.tum'); g0=gt[0]
def yaw(q):
    x,y,z,w=q; return math.atan2(2*(w*z+x*y),1-2*(y*y+z*z))
truth_xy=(g0[1],g0[2]); truth_h=math.degrees(yaw(g0[4:8]))
run=dict(l.strip().split('=',1) for l in open(O+'/run.txt') if '=' in l)
lat,lon,alt=map(float,run['map_georeference'].split(',')); h=float(run['map_georeference_heading_deg'])
# lat/lon to ENU at the sim origin (small area: local tangent approximation good to mm over km)
lat0,lon0=48.137154,11.576124
a=6378137.0; e2=6.69437999014e-3
def enu(lat,lon):
    s=math.sin(math.radians(lat0)); N=a/math.sqrt(1-e2*s*s); M=a*(1-e2)/(1-e2*s*s)**1.5
    return (math.radians(lon-lon0)*N*math.cos(math.radians(lat0)), math.radians(lat-lat0)*M)
x,y=enu(lat,lon)
print('graph: origin %.2f m off, heading %.3f deg off'%(math.hypot(x-truth_xy[0],y-truth_xy[1]), (h-truth_h+180)%360-180))
# raw fit: odometry sensor positions at fix times vs fixes (antenna), 2-D Kabsch
o=tum(O+'/o.tum'); ot=[r[0] for r in o]; g=tum(O+'/g.tum')
P=[];Q=[]
for r in g:
    k=bisect.bisect_left(ot,r[0])
    if k<=0 or k>=len(o): continue
    f=(r[0]-o[k-1][0])/(o[k][0]-o[k-1][0]); P.append([(1-f)*o[k-1][i]+f*o[k][i] for i in (1,2)]); Q.append(r[1:3])
n=len(P); cp=[sum(p[i] for p in P)/n for i in (0,1)]; cq=[sum(q[i] for q in Q)/n for i in (0,1)]
sxx=sum((p[0]-cp[0])*(q[0]-cq[0])+(p[1]-cp[1])*(q[1]-cq[1]) for p,q in zip(P,Q)); sxy=sum((p[0]-cp[0])*(q[1]-cq[1])-(p[1]-cp[1])*(q[0]-cq[0]) for p,q in zip(P,Q))
th=math.atan2(sxy,sxx); c,s=math.cos(th),math.sin(th)
tx=cq[0]-(c*cp[0]-s*cp[1]); ty=cq[1]-(s*cp[0]+c*cp[1])
print('raw fixes fit: origin %.2f m off, heading %.3f deg off (%d fixes)'%(math.hypot(tx-truth_xy[0],ty-truth_xy[1]), (math.degrees(th)-truth_h+180)%360-180, n))

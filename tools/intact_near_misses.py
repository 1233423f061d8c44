#!/usr/bin/python3
"""The near misses on intact tiles: for every tile of eval runs that detection.json
calls neither broken nor borderline, the highest sequential evidence (window
CUSUM; condemned at 2), strength and free-space violation share (rays >= 15)
its stored reports reached, and its distance to the nearest truth box (kind).
Highest CUSUM first; TOP=N rows (25).
usage: intact_near_misses.py RUN_DIR ...  (eval_map_health.sh runs: map.db,
detection.json, dataset/truth/regions.json)
(docs/results.md, "Session 22: industrial-corrupt-s177's false flag")"""
import json, sqlite3, sys, os
T=20.0  # the simulated maps' tile size (m)
rows=[]
for d in sys.argv[1:]:
    det=json.load(open(d+'/detection.json'))
    skip={tuple(t['key']) for k in ('true','borderline') for t in det.get(k,[])}
    false={tuple(k) for k in det.get('false',[])}
    reg=json.load(open(d+'/dataset/truth/regions.json'))
    boxes=[(r['kind'],r['corners_m']) for s in ('corruptions','changes') for r in reg.get(s,[])]
    db=sqlite3.connect(d+'/map.db')
    best={}
    for ix,iy,dj in db.execute('select ix,iy,detail_json from mismatch_reports'):
        if (ix,iy) in skip: continue
        x=json.loads(dj)
        seq=x.get('sequential_evidence',0.0); st=x.get('strength',-9)
        vs=x['violating_rays']/x['rays'] if x.get('rays',0)>=15 else 0.0
        b=best.setdefault((ix,iy),[0.0,-9.0,0.0,False])
        b[0]=max(b[0],seq); b[1]=max(b[1],st); b[2]=max(b[2],vs); b[3]=b[3] or x.get('condemns',False)
    for (ix,iy),b in best.items():
        dist={}
        for kind,c in boxes:
            xs=[p[0] for p in c]; ys=[p[1] for p in c]
            dx=max(min(xs)-(ix+1)*T,0,ix*T-max(xs)); dy=max(min(ys)-(iy+1)*T,0,iy*T-max(ys))
            dd=(dx*dx+dy*dy)**.5
            dist[kind]=min(dist.get(kind,1e9),dd)
        near=min(dist.items(),key=lambda kv:kv[1]) if dist else ('-',1e9)
        rows.append((b[0],os.path.basename(d.rstrip('/')),ix,iy,b[1],b[2],b[3],(ix,iy) in false,near))
rows.sort(reverse=True)
print('%-26s %-8s %6s %6s %6s %-5s %-5s %s'%('run','tile','seq','str','viol','cond','false','nearest box (kind, m)'))
for r in rows[:int(os.environ.get('TOP','25'))]:
    near='-' if r[8][0]=='-' else '%s %.2f'%r[8]
    print('%-26s %-8s %6.2f %6.2f %6.3f %-5s %-5s %s'%(r[1],'%d,%d'%(r[2],r[3]),r[0],r[4],r[5],r[6],r[7],near))

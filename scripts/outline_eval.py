"""Scores the time-to-contact regions of `agv ttc --json` against a render's truth.

Usage: outline_eval.py DIR FRAMES [SURFACE_ID]

DIR holds an `agv render` (frames.json, ids_NNNN.png) and, for each frame i listed in FRAMES
(comma-separated), ttc_i.json from `agv ttc DIR/left_i.png DIR/left_{i+1}.png --outlines --json`.
For every closed contour and outline it takes the pixels it encloses, the surface (id image)
most of them show and that surface's median true time to contact (frames.json), and prints, for
the regions on SURFACE_ID (default 8: the jack of `worlds/oncoming_jack.toml`), a tuple of
(frame, kind, surface, share of the enclosed pixels on it, share of inlying constraints, tau,
true tau, tau from the area rate, tau from the divergence, enclosed pixels), then a summary by
the share of inliers. The median true tau of a surface suits a frontal face such as the jack's,
not a rack seen obliquely (tests/ttc.rs scores against the truth at each region's own points).
Run it with /var/tmp/agv-venv/bin/python (scripts/setup.sh makes it).
"""
import json, sys, numpy as np
from PIL import Image, ImageDraw
d=json.load(open(sys.argv[1]+'/frames.json'))['frames']
frames=[int(x) for x in sys.argv[2].split(',')]
target=int(sys.argv[3]) if len(sys.argv)>3 else 8
rows=[]
for i in frames:
    js=json.load(open(f'{sys.argv[1]}/ttc_{i}.json'))
    ids=np.array(Image.open(f'{sys.argv[1]}/ids_{i:04d}.png'))
    if ids.ndim==3: ids=ids[...,0].astype(np.int64)+256*ids[...,1]
    surf={s['id']:s['tau_frames'][1] for s in d[i]['surfaces']}
    for r in js['contours']:
        pts=[tuple(p) for p in r['points']]
        m=Image.new('L',(ids.shape[1],ids.shape[0]),0); ImageDraw.Draw(m).polygon(pts,fill=1)
        mk=np.array(m).astype(bool)
        if mk.sum()==0: continue
        v,c=np.unique(ids[mk],return_counts=True)
        k=c.argmax(); sid=int(v[k]); share=c[k]/mk.sum()
        tt=surf.get(sid)
        t=r['tau_frames']
        rows.append((i,r['kind'],sid,share,r['inliers']/max(1,r['constraints']),t,tt,r['tau_area_frames'],r['tau_divergence_frames'],mk.sum()))
for row in rows:
    if row[2]==target: print('JACK' ,row)
import math
print('all outlines: n',sum(1 for r in rows if r[1]=='outline'))
for lo,hi in [(0,0.5),(0.5,0.6),(0.6,0.7),(0.7,0.8),(0.8,0.9),(0.9,1.01)]:
    sel=[r for r in rows if r[1]=='outline' and lo<=r[4]<hi]
    err=[abs(r[5]-r[6])/r[6] for r in sel if r[5] is not None and r[6] and r[3]>=0.8]
    mixed=sum(1 for r in sel if r[3]<0.8)
    near=[r for r in sel if r[5] is not None and r[6] and r[5]<0.6*r[6]]
    print(f'inliers {lo}-{hi}: {len(sel)} outlines, mixed {mixed}, on one surface with tau {len(err)}, med err {np.median(err) if err else float("nan"):.3f} p90 {np.percentile(err,90) if err else float("nan"):.3f}, tau < 0.6 truth: {len(near)}')

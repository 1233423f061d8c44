#!/usr/bin/python3
"""Every condemning report ("condemns": true) of eval runs, counted by the kind of window
(judged by the window test or thin; per-observation test or window CUSUM) and the tile's truth
(detection.json: broken, borderline, else intact); intact and borderline thin crossings listed.
usage: condemnation_kinds.py RUN_DIR ...  (eval_map_health.sh runs: map.db + detection.json)
(docs/results.md, "Session 19: the fusion's delay after a condemnation")"""
import json, sqlite3, sys, collections
T0 = 1546300800000
tot = collections.Counter(); lines = []
for d in sys.argv[1:]:
    det = json.load(open(d + '/detection.json'))
    truth = {tuple(t['key']): 'broken' for t in det['true']}
    truth.update({tuple(t['key']): 'borderline' for t in det['borderline']})
    unsighted = set()
    db = sqlite3.connect(d + '/map.db')
    for ix, iy, t, pts, dj in db.execute("select ix, iy, observed_unix_ms, points_in_tile, detail_json from mismatch_reports where detail_json like '%\"condemns\":true%' order by observed_unix_ms"):
        dd = json.loads(dj)
        kind = ('judged' if dd['window_judged'] else 'thin') + '/' + ('obs' if dd['observations_condemn'] else 'cusum')
        tr = truth.get((ix, iy), 'unsighted' if (ix, iy) in unsighted else 'intact')
        tot[(tr, kind)] += 1
        if tr == 'intact' or (tr == 'borderline' and kind == 'thin/obs'):
            lines.append('%s (%d,%d) %s t=%.1f pts=%d rays=%d obs_ev=%.1f seq=%.2f' % (d.rstrip('/').split('/')[-1], ix, iy, kind, (t - T0) / 1000, pts, dd['rays'], dd['observation_evidence'], dd['sequential_evidence']))
for k, v in sorted(tot.items()): print(k, v)
print('\n'.join(lines))

#!/usr/bin/python3
"""Census of the validity fusion's delay after the detector condemned a tile
(docs/results.md, "Session 19: the fusion's delay after a condemnation").

For each truly broken, detected tile of a run (eval-detection's detection.json)
it reads the tile's reports from the run's map.db, replays the fusion rule
(mapserver/validity_fusion.cpp, default settings, v6 or v7) in observed order,
and prints: condemnation time (first report with "condemns": true), flag time,
the delay, and for a delay > --min-delay which condition of step 6 held the
flag at the condemnation and which report released it. A copy of the rule for
one simulated pass: it leaves out age decay (half life 2 days against a
300 s run), versions and clocks (every report is for the head), and takes
times from the simulator's epoch (T0).
usage: fusion_delay_census.py [--rule v6|v7] [--min-delay S] RUN_DIR ...
  RUN_DIR: an eval_map_health.sh run (map.db with the reports, detection.json).
The replay is checked against detection.json's flag times (stderr: "replay
disagrees on N"; 0 when --rule is the rule that scored the run).
"""
import argparse, json, math, sqlite3, sys, statistics

T0 = 1546300800000  # fleetmap sim's start, 2019-01-01 (detail stamp_s 0)
S = dict(thin=True, vs=0.45, vb=0.95, pose_ref=0.25, pts_ref=50.0, crw=2.0, prior=1.0, flag_below=0.5,
         min_reports=2, min_q=0.25, min_points=100, condemn_b=0.9, supersede_ms=60000)

def assess(r):
    d = json.loads(r['detail'])
    e = d['evidence']
    if e == 'suspect' and d.get('judgement') == 'broken': e = 'broken'
    condemns = e == 'broken' and d.get('condemns', False)
    byobs = condemns and d.get('observations_condemn', False) and (d.get('window_judged', False) or S['thin'])
    intact = 1 - (S['vb'] if e == 'broken' else S['vs'] if e == 'suspect' else 0.0)
    pd = r['pd']; ramp = min(1, max(0, (pd - 0.3) / 1.2))
    intact *= 1 - 0.5 * ramp
    b = 1 - intact
    pq = 1 / (1 + (r['std'] / S['pose_ref']) ** 2)
    n = r['pts']
    q = pq * (1.0 if byobs else n / (n + S['pts_ref']))
    return dict(b=b, q=q, reps=S['crw'] if condemns else 1.0, byobs=byobs, condemns=condemns, d=d, e=e)

def replay(reports):
    """yields (report, assessment, state) after each report; state: score, strong, points, condemned, flagged"""
    contrib = []  # counted (t, q, reps, b, pts, strong, byobs, weak)
    verdicts = []
    flagged = False
    for r in reports:
        a = assess(r)
        t = r['t']
        if a['b'] < S['condemn_b'] and any(t < v and v - t <= S['supersede_ms'] for v in verdicts):
            yield r, a, None; continue
        c = dict(t=t, q=a['q'], reps=a['reps'], b=a['b'], pts=r['pts'], strong=a['q'] >= S['min_q'], byobs=a['byobs'])
        contrib.append(c)
        if a['b'] >= S['condemn_b']:
            verdicts.append(t)
            contrib = [x for x in contrib if not (x['b'] < S['condemn_b'] and x['t'] < t and t - x['t'] <= S['supersede_ms'])]
        sw = sum(x['q'] * x['reps'] for x in contrib)  # ages negligible (half life 2 d)
        si = sum(x['q'] * x['reps'] * (1 - x['b']) for x in contrib)
        score = (S['prior'] + si) / (S['prior'] + sw)
        strong = sum(x['reps'] for x in contrib if x['strong'])
        pts = sum(x['pts'] for x in contrib if x['strong'])
        condemned = any(x['byobs'] and x['strong'] for x in contrib)
        enough_n = strong >= S['min_reports'] - 1e-9
        enough_p = pts >= S['min_points'] or condemned
        st = dict(score=score, strong=strong, pts=pts, enough_n=enough_n, enough_p=enough_p)
        if not flagged and enough_n and enough_p and score < S['flag_below']:
            flagged = True; st['flag'] = True
        elif flagged and score > 0.7:
            flagged = False
        st['flagged'] = flagged
        yield r, a, st

def why(st):
    out = []
    if st['score'] >= S['flag_below']: out.append('score %.2f' % st['score'])
    if not st['enough_n']: out.append('reports %.1f<2' % st['strong'])
    if not st['enough_p']: out.append('points %d<100' % st['pts'])
    return ','.join(out) or 'none'

def run(rundir, rows):
    det = json.load(open(rundir + '/detection.json'))
    db = sqlite3.connect(rundir + '/map.db')
    name = rundir.rstrip('/').split('/')[-1]
    for t in det['true']:
        if not t.get('detected'): continue
        ix, iy = t['key']
        reps = [dict(id=i, t=o, pts=p, std=s, pd=pd, detail=dj) for i, o, p, s, pd, dj in db.execute(
            'select id, observed_unix_ms, points_in_tile, pose_std_m, pose_disagreement_m, detail_json from mismatch_reports '
            'where ix=? and iy=? order by observed_unix_ms, id', (ix, iy))]
        cond_t = None; flag_t = None; held = None; cond_info = None; release = None
        for r, a, st in replay(reps):
            if cond_t is None and a['condemns']:
                cond_t = r['t']; d = a['d']
                cond_info = dict(judged=d['window_judged'], obs=d['observations_condemn'], pts=r['pts'],
                                 rays=d['rays'], q=a['q'], cusum=d['sequential_evidence'])
                if st is not None and not st.get('flag') and not st['flagged']: held = why(st)
            if st is not None and st.get('flag') and flag_t is None:
                flag_t = r['t']; d = a['d']
                release = '%s win (%s, %d pts, q %.2f%s)' % (a['e'], 'judged' if d['window_judged'] else 'thin', r['pts'], a['q'],
                                                       ', condemns' if a['condemns'] else '')
        if cond_t is None: continue
        if t.get('latency_damage_s') is None: continue
        first = t['seen_damage_s'] + t['latency_damage_s']
        mine = (flag_t - T0) / 1000.0 if flag_t else None
        nreports_between = sum(1 for r in reps if cond_t < r['t'] <= (flag_t or cond_t))
        rows.append(dict(run=name, tile='%d,%d' % (ix, iy), latency=t['latency_damage_s'],
                         cond_s=(cond_t - T0) / 1000.0, flag_s=first, replay_flag_s=mine,
                         delay=first - (cond_t - T0) / 1000.0, held=held or '-', release=release,
                         between=nreports_between, **{'c_' + k: v for k, v in cond_info.items()}))

ap = argparse.ArgumentParser()
ap.add_argument('--rule', choices=['v6', 'v7'], default='v7')
ap.add_argument('--min-delay', type=float, default=1.0)
ap.add_argument('runs', nargs='+')
ARGS = ap.parse_args()
S['thin'] = ARGS.rule == 'v7'
rows = []
for d in ARGS.runs:
    run(d, rows)
bad = [r for r in rows if r['replay_flag_s'] is None or abs(r['replay_flag_s'] - r['flag_s']) > 0.051]
print('tiles %d, replay disagrees on %d' % (len(rows), len(bad)), file=sys.stderr)
for r in bad: print('  disagree', r['run'], r['tile'], r['flag_s'], r['replay_flag_s'], file=sys.stderr)
delays = sorted(r['delay'] for r in rows)
def q(p): return delays[min(len(delays) - 1, int(math.ceil(p * len(delays))) - 1)]
print('delay (flag - condemnation), %d tiles: median %.2f s, p90 %.2f, max %.2f; > 0.05 s: %d, > 1 s: %d, > 2 s: %d' % (
    len(delays), statistics.median(delays), q(0.9), delays[-1], sum(x > 0.05 for x in delays), sum(x > 1 for x in delays), sum(x > 2 for x in delays)))
print('| run | tile | latency (s) | condemned (s) | flagged (s) | delay (s) | condemning window | held by | reports between | released by |')
print('|---|---|---|---|---|---|---|---|---|---|')
for r in sorted(rows, key=lambda r: -r['delay']):
    if r['delay'] <= ARGS.min_delay: continue
    cw = '%s, %s, %d pts, %d rays, q %.2f' % ('judged' if r['c_judged'] else 'thin', 'obs' if r['c_obs'] else 'cusum', r['c_pts'], r['c_rays'], r['c_q'])
    print('| %s | %s | %.1f | %.1f | %.1f | %.1f | %s | %s | %d | %s |' % (r['run'], r['tile'], r['latency'], r['cond_s'], r['flag_s'], r['delay'], cw, r['held'], r['between'], r['release']))

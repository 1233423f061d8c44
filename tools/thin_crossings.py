#!/usr/bin/python3
"""Thin crossings and what the fusion makes of them (docs/results.md, "Session 20: fast fusion
that spares intact tiles"). A thin crossing: the robot's per-observation test condemned a tile
("condemns", "observations_condemn") on a window too thin for the window test ("window_judged"
false). Fusion v6 discounts it for its points; v7 weighs it at once; v8 weighs it at once until
the robot's next judged window of the tile in the pass (60 s): ok withdraws it, broken keeps it
(mapserver/validity_fusion.cpp, step 3c).

  thin_crossings.py list RUN_DIR ...       every thin crossing: truth, its window, the robot's
                                           next judged windows (evidence, points, seconds after)
  thin_crossings.py compare RUN_DIR ...    per run, replayed with v6, v7 and v8: final flags by
                                           truth, tiles flagged for a while and cleared (which,
                                           for how long), broken tiles flagged more than once,
                                           and the latency of the first flag (what
                                           eval-detection scores) and of the last one (the flag
                                           that stays)
RUN_DIR: an eval_map_health.sh run (map.db with the reports, detection.json for the truth and
seen_damage_s). A copy of the rule for one simulated pass: no age decay (half life 2 days
against a 300 s run), no versions or clocks. Checked against detection.json's first flags
("replay disagrees on N" on stderr; 0 when RUN_DIR was scored with the replayed rule).
"""
import collections, json, math, sqlite3, statistics, sys

T0 = 1546300800000  # fleetmap sim's start (detail stamp_s 0)
S = dict(vs=0.45, vb=0.95, pose_ref=0.25, pts_ref=50.0, crw=2.0, prior=1.0, flag_below=0.5, unflag=0.7,
         min_reports=2, min_q=0.25, min_points=100, condemn_b=0.9, supersede_ms=60000)


def assess(r, thin_on):
    d = json.loads(r['detail'])
    raw = e = d['evidence']
    if e == 'suspect' and d.get('judgement') == 'broken':
        e = 'broken'
    condemns = e == 'broken' and d.get('condemns', False)
    judged = d.get('window_judged', False)
    obs = condemns and d.get('observations_condemn', False)
    byobs = obs and (judged or thin_on)
    intact = 1 - (S['vb'] if e == 'broken' else S['vs'] if e == 'suspect' else 0.0)
    intact *= 1 - 0.5 * min(1, max(0, (r['pd'] - 0.3) / 1.2))
    pq = 1 / (1 + (r['std'] / S['pose_ref']) ** 2)
    q6 = pq * r['pts'] / (r['pts'] + S['pts_ref'])
    return dict(b=1 - intact, q=pq if byobs else q6, q6=q6, reps=S['crw'] if condemns else 1.0, byobs=byobs,
                thin=obs and not judged and thin_on, raw=raw, judged=judged, stamp=d.get('stamp_s'), d=d)


def replay(reps, rule):
    """flag events [(on|off, stamp_s)] of one tile's reports (observed order) under v6, v7 or v8"""
    contrib, verdicts, events = [], [], []
    flagged = rests = False
    for r in reps:
        a = assess(r, rule != 'v6')
        t = r['t']
        if a['b'] < S['condemn_b'] and any(t < v and v - t <= S['supersede_ms'] for v in verdicts):
            continue
        withdrew = False
        if rule == 'v8' and a['judged'] and a['raw'] in ('ok', 'broken'):
            for c in contrib:
                if c['standing'] and c['robot'] == r['robot'] and c['t'] < t and t - c['t'] <= S['supersede_ms']:
                    c['standing'] = False
                    if a['raw'] == 'ok':
                        c['q'], c['byobs'], withdrew = c['q6'], False, True
        contrib.append(dict(t=t, q=a['q'], q6=a['q6'], reps=a['reps'], b=a['b'], pts=r['pts'], byobs=a['byobs'],
                            robot=r['robot'], standing=a['thin'] and rule == 'v8'))
        if a['b'] >= S['condemn_b']:
            verdicts.append(t)
            contrib = [x for x in contrib if not (x['b'] < S['condemn_b'] and x['t'] < t and t - x['t'] <= S['supersede_ms'])]
        sw = sum(x['q'] * x['reps'] for x in contrib)
        si = sum(x['q'] * x['reps'] * (1 - x['b']) for x in contrib)
        score = (S['prior'] + si) / (S['prior'] + sw)
        strong = [x for x in contrib if x['q'] >= S['min_q']]
        enough = sum(x['reps'] for x in strong) >= S['min_reports'] - 1e-9 and (
            sum(x['pts'] for x in strong) >= S['min_points'] or any(x['byobs'] for x in strong))
        flags = enough and score < S['flag_below']
        standing = any(x['standing'] for x in contrib)
        if flagged and withdrew and rests and not standing:
            rests = False
            if not flags:
                flagged = False
                events.append(('off', a['stamp']))
                continue
        if not flagged and flags:
            flagged, rests = True, standing
            events.append(('on', a['stamp']))
        elif flagged and score > S['unflag']:
            flagged = False
            events.append(('off', a['stamp']))
    return events


def load(run):
    det = json.load(open(run + '/detection.json'))
    truth = {tuple(t['key']): 'broken' for t in det['true']}
    truth.update({tuple(t['key']): 'borderline' for t in det['borderline']})
    tiles = collections.defaultdict(list)
    db = sqlite3.connect(run + '/map.db')
    for i, o, p, s, pd, dj, rb, ix, iy in db.execute(
            'select id, observed_unix_ms, points_in_tile, pose_std_m, pose_disagreement_m, detail_json, robot_id, ix, iy '
            'from mismatch_reports order by observed_unix_ms, id'):
        tiles[(ix, iy)].append(dict(id=i, t=o, pts=p, std=s, pd=pd, detail=dj, robot=rb))
    return det, truth, tiles


def p90(v):
    v = sorted(v)
    return v[min(len(v), max(int(math.ceil(0.9 * len(v))), 1)) - 1]


def fmt(v):
    return '-' if v is None else '%.2f' % v


def name_of(run):
    return run.rstrip('/').split('/')[-1]


def cmd_list(runs):
    for run in runs:
        det, truth, tiles = load(run)
        for k, reps in sorted(tiles.items()):
            for i, r in enumerate(reps):
                d = json.loads(r['detail'])
                if not (d.get('condemns') and d.get('observations_condemn') and not d.get('window_judged')):
                    continue
                nxt = [(x, json.loads(x['detail'])) for x in reps[i + 1:] if x['robot'] == r['robot']]
                nxt = ['%s%d@%.1f' % (e['evidence'][0], x['pts'], (x['t'] - r['t']) / 1000) for x, e in nxt if e.get('window_judged')][:4]
                print('%s (%d,%d) %s: t %.1f s, %d points (%d unexplained, %d inliers), %d rays (%d violating), '
                      'evidence %.1f nats (window %.2f, %d new places) | next judged: %s' % (
                          name_of(run), k[0], k[1], truth.get(k, 'intact'), (r['t'] - T0) / 1000, r['pts'], d['unexplained'],
                          d['inliers'], d['rays'], d['violating_rays'], d['observation_evidence'], d['observation_llr'],
                          d['observation_new_places'], ' '.join(nxt) or '-'))


def cmd_compare(runs):
    rules = ('v6', 'v7', 'v8')
    print('| run | broken | false flags v6 / v7 / v8 | flagged for a while v6 / v7 / v8 | broken flagged twice v6 / v8 '
          '(first / last latency) | latency median first / last flag v6 -> v8 (s) | latency p90 first / last flag v6 -> v8 (s) |')
    print('|---|---|---|---|---|---|---|')
    disagree = 0
    for run in runs:
        det, truth, tiles = load(run)
        seen = {tuple(t['key']): t['seen_damage_s'] for t in det['true'] if t.get('seen_damage_s') is not None}
        stored_first = {tuple(t['key']): t['seen_damage_s'] + t['latency_damage_s'] for t in det['true']
                        if t.get('latency_damage_s') is not None}
        rule_of_run = 'v8' if det.get('rules', {}).get('fusion_rule') == 'validity-fusion-v8' else None
        row = {}
        for rule in rules:
            false, transient, twice, first, last = 0, [], [], [], []
            for k, reps in tiles.items():
                ev = replay(reps, rule)
                tr = truth.get(k, 'intact')
                final = bool(ev) and ev[-1][0] == 'on'
                ons = [s for e, s in ev if e == 'on']
                if tr == 'intact' and final:
                    false += 1
                if tr != 'broken' and ons and not final:
                    off = [s for e, s in ev if e == 'off'][-1]
                    transient.append('%s (%d,%d) %.0f s' % (tr, k[0], k[1], off - ons[0]))
                if tr == 'broken' and k in seen and ons:
                    first.append(ons[0] - seen[k])
                    last.append(ons[-1] - seen[k])
                    if len(ons) > 1:
                        twice.append('(%d,%d) %.1f/%.1f' % (k[0], k[1], ons[0] - seen[k], ons[-1] - seen[k]))
                    if rule == rule_of_run and k in stored_first and abs(stored_first[k] - ons[0]) > 0.051:
                        disagree += 1
            row[rule] = dict(false=false, transient=transient, twice=twice, first=first, last=last)
        med = lambda v: statistics.median(v) if v else None
        q90 = lambda v: p90(v) if v else None
        lat = lambda f: ' -> '.join('%s / %s' % (fmt(f(row[r]['first'])), fmt(f(row[r]['last']))) for r in ('v6', 'v8'))
        print('| %s | %d | %s | %s | %s | %s | %s |' % (
            name_of(run), len(det['true']), ' / '.join(str(row[r]['false']) for r in rules),
            ' / '.join(', '.join(row[r]['transient']) or '0' for r in rules),
            ' / '.join(', '.join(row[r]['twice']) or '-' for r in ('v6', 'v8')), lat(med), lat(q90)))
    print('replay disagrees on %d (first flags of runs scored with v8)' % disagree, file=sys.stderr)


if __name__ == '__main__':
    if len(sys.argv) < 3 or sys.argv[1] not in ('list', 'compare'):
        sys.exit(__doc__)
    (cmd_list if sys.argv[1] == 'list' else cmd_compare)(sys.argv[2:])

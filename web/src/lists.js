// The side lists: versions awaiting review (Approve / Reject), recent commits
// (the change feed, newest first) and recent mismatch reports. Built with DOM
// calls and textContent only: server text is never parsed as HTML.
import { isoTime, percent, tileLabel, timeAgo } from './format.js';

export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'class') node.className = v;
    else if (k === 'text') node.textContent = v;
    else if (k.startsWith('on')) node.addEventListener(k.slice(2), v);
    else if (k === 'dataset') Object.assign(node.dataset, v);
    else node.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children) if (c !== null && c !== undefined) node.append(c);
  return node;
}

function empty(text) {
  return el('li', { class: 'empty', text });
}

function tileButton(ix, iy, onTile) {
  return el('button', { class: 'link tile-ref', type: 'button', text: `tile ${tileLabel(ix, iy)}`, onclick: () => onTile(ix, iy) });
}

function sourceBadge(source) {
  return el('span', { class: `badge source-${source}`, text: source });
}

// proposals: TileVersion objects; actions.approve(v) / reject(v, reason) return promises.
export function renderProposals(list, proposals, { onTile, approve, reject, canReview }) {
  list.replaceChildren();
  if (proposals.length === 0) {
    list.append(empty('No versions await review.'));
    return;
  }
  for (const v of proposals) {
    const error = el('div', { class: 'error', role: 'alert', hidden: true });
    const reason = el('input', { type: 'text', class: 'reason', placeholder: 'reason (optional)', 'aria-label': 'rejection reason' });
    const buttons = [];
    const run = async (action) => {
      error.hidden = true;
      buttons.forEach((b) => (b.disabled = true));
      try {
        await action();
      } catch (e) {
        error.textContent = e.display || e.message;
        error.hidden = false;
        buttons.forEach((b) => (b.disabled = false));
      }
    };
    const approveButton = el('button', { class: 'approve', type: 'button', text: 'Approve', onclick: () => run(() => approve(v)) });
    const rejectButton = el('button', { class: 'reject', type: 'button', text: 'Reject', onclick: () => run(() => reject(v, reason.value)) });
    buttons.push(approveButton, rejectButton);
    if (!canReview) buttons.forEach((b) => (b.title = 'needs an operator token'));
    list.append(
      el(
        'li',
        { class: 'proposal', dataset: { ix: v.ix, iy: v.iy, version: v.version } },
        el('div', { class: 'row' }, tileButton(v.ix, v.iy, onTile), el('span', { class: 'version', text: `v${v.version}` }), sourceBadge(v.source),
          el('span', { class: 'muted', text: `based on v${v.parent_version ?? '—'}` })),
        el('div', { class: 'row muted' }, el('span', { text: `${v.author} · ${timeAgo(v.created_unix_ms)}`, title: isoTime(v.created_unix_ms) }),
          el('span', { text: `${v.point_count.toLocaleString('en-US')} pts` })),
        v.message ? el('div', { class: 'message', text: v.message }) : null,
        el('div', { class: 'row actions' }, approveButton, rejectButton, reason),
        error,
      ),
    );
  }
}

// changes: TileVersion objects of the change feed, newest first.
export function renderCommits(list, changes, { onTile }) {
  list.replaceChildren();
  if (changes.length === 0) {
    list.append(empty('No commits yet.'));
    return;
  }
  for (const c of changes) {
    list.append(
      el(
        'li',
        { class: 'commit', dataset: { ix: c.ix, iy: c.iy, version: c.version } },
        el('div', { class: 'row' }, el('span', { class: 'rev', text: `r${c.revision}` }), tileButton(c.ix, c.iy, onTile),
          el('span', { class: 'version', text: `v${c.version}` }), sourceBadge(c.source), c.rollback_of ? el('span', { class: 'badge', text: `rollback of v${c.rollback_of}` }) : null),
        el('div', { class: 'row muted' }, el('span', { class: 'author', text: c.author }),
          el('span', { text: timeAgo(c.created_unix_ms), title: isoTime(c.created_unix_ms) })),
        c.message ? el('div', { class: 'message', text: c.message }) : null,
      ),
    );
  }
}

export function renderReports(list, reports, { onTile }) {
  list.replaceChildren();
  if (reports.length === 0) {
    list.append(empty('No mismatch reports.'));
    return;
  }
  for (const r of reports) {
    const bad = r.inlier_ratio < 0.5 || r.free_space_violation_ratio > 0.2;
    list.append(
      el(
        'li',
        { class: `report${bad ? ' bad' : ''}`, dataset: { ix: r.ix, iy: r.iy, id: r.id } },
        el('div', { class: 'row' }, tileButton(r.ix, r.iy, onTile), el('span', { class: 'robot', text: r.robot_id }),
          el('span', { class: 'muted', text: timeAgo(r.observed_unix_ms || r.received_unix_ms), title: isoTime(r.observed_unix_ms || r.received_unix_ms) })),
        el('div', { class: 'row metrics' },
          el('span', { text: `inliers ${percent(r.inlier_ratio)}` }),
          el('span', { text: `unexplained ${percent(r.unexplained_ratio)}` }),
          el('span', { text: `free-space ${percent(r.free_space_violation_ratio)}` }),
          el('span', { text: `Δpose ${Number(r.pose_disagreement_m).toFixed(2)} m` })),
      ),
    );
  }
}


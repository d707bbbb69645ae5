"""Self-contained, keyboard-driven HTML review pages, and the import of what reviewers export from them.

Two pages share one script:

- the **cluster gallery** (paper: 68 of 100 clusters discarded by eye): one card per cluster with its size and
  the members nearest, around the median and farthest from the centroid; ``k`` keep, ``d`` discard;
- the **manual review** batches: one card per image; keys ``1``-``7`` toggle the paper's seven exclusion
  reasons (:data:`REASONS`), ``a`` accepts, ``t`` writes a free-text note.

Both: arrows (or ``n``/``p``) move, ``u`` clears, ``e`` exports. Thumbnails are embedded (``data:`` URIs), so a
page is one file that can be mailed to a reviewer; marks survive a reload (``localStorage``). The export is a
JSON file (downloaded, and shown in the page) that names the clustering or review run it belongs to;
:func:`import_cluster_decisions` and :func:`import_review_decisions` refuse a file made for another run, then
append its decisions to a JSON-lines log that only grows.
"""

from __future__ import annotations

import base64
import html
import json
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.fileio import append_jsonl, atomic_write_text

#: The paper's seven reasons for exclusion in manual review, with the share of exclusions it reports.
REASONS: tuple[tuple[str, str, float], ...] = (
    ("not_freehand", "Not freehand (traced, printed, digital)", 0.30),
    ("no_full_figure", "No full-bodied human figure", 0.24),
    ("personal_information", "Personal information visible", 0.20),
    ("protected_ip", "Protected intellectual property", 0.15),
    ("wrong_orientation", "Wrong orientation", 0.04),
    ("out_of_domain", "Out of domain", 0.04),
    ("vulgar", "Vulgar", 0.03),
)
REASON_NAMES = tuple(name for name, _, _ in REASONS)


class DecisionError(AmateurDrawingsError):
    """A decisions file is malformed, or belongs to another clustering or review run."""


def thumbnail_data_uri(image: np.ndarray, size_px: int, quality: int = 80) -> str:
    """An RGB uint8 image shrunk to fit ``size_px`` as a ``data:image/jpeg;base64`` URI."""
    height, width = image.shape[:2]
    factor = min(1.0, size_px / max(height, width))
    if factor < 1:
        image = cv2.resize(image, (max(1, round(width * factor)), max(1, round(height * factor))),
                           interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".jpg", np.ascontiguousarray(image[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise OSError("OpenCV could not encode a thumbnail")
    return "data:image/jpeg;base64," + base64.b64encode(encoded.tobytes()).decode("ascii")


_STYLE = """
body{font-family:system-ui,sans-serif;margin:0;background:#eee}
header{position:sticky;top:0;background:#222;color:#eee;padding:8px 12px;z-index:2;font-size:14px}
header kbd{background:#444;border-radius:3px;padding:0 4px}
#cards{display:flex;flex-wrap:wrap;gap:10px;padding:10px}
.card{background:#fff;border:3px solid #ccc;border-radius:6px;padding:6px;max-width:760px}
.card.current{border-color:#1f6feb;box-shadow:0 0 0 3px #1f6feb55}
.card.keep{background:#e6ffe6}.card.discard,.card.exclude{background:#ffe6e6}
.card h3{margin:2px 0 4px;font-size:14px}.card img{margin:1px;vertical-align:top}
.group{font-size:11px;color:#555;margin-top:3px}
.reasons label{display:block;font-size:12px}.note{width:95%;font-size:12px}
#exportbox{width:98%;height:120px;font-family:monospace;font-size:11px;margin:10px}
"""

_SCRIPT = r"""
(function(){
const data = JSON.parse(document.getElementById('page-data').textContent);
const storeKey = 'amateur-drawings:' + data.kind + ':' + data.run_id + ':' + data.batch;
let state = {};
try { state = JSON.parse(localStorage.getItem(storeKey) || '{}'); } catch (e) { state = {}; }
const cards = Array.from(document.querySelectorAll('.card'));
let current = 0;
function save(){ try { localStorage.setItem(storeKey, JSON.stringify(state)); } catch (e) {} }
function entry(key){ if(!state[key]) state[key] = {decision:null, reasons:[], note:''}; return state[key]; }
function render(){
  cards.forEach((card, i) => {
    const s = state[card.dataset.key] || {decision:null, reasons:[], note:''};
    card.classList.toggle('current', i === current);
    card.classList.remove('keep','discard','exclude');
    if (s.decision) card.classList.add(s.decision);
    card.querySelector('.status').textContent = s.decision ? s.decision + (s.reasons.length ? ' (' + s.reasons.join(', ') + ')' : '') : 'undecided';
    card.querySelectorAll('.reasons input').forEach(box => { box.checked = s.reasons.includes(box.value); });
    const note = card.querySelector('.note'); if (note && document.activeElement !== note) note.value = s.note || '';
  });
  const decided = cards.filter(c => state[c.dataset.key] && state[c.dataset.key].decision).length;
  document.getElementById('progress').textContent = decided + ' / ' + cards.length + ' decided';
}
function move(delta){ current = Math.max(0, Math.min(cards.length - 1, current + delta)); render(); cards[current].scrollIntoView({block:'nearest'}); }
function mark(decision){ const e = entry(cards[current].dataset.key); e.decision = decision; if (decision !== 'exclude') e.reasons = []; save(); move(1); render(); }
function toggleReason(index){
  const name = data.reasons[index]; if (!name) return;
  const e = entry(cards[current].dataset.key);
  e.reasons = e.reasons.includes(name) ? e.reasons.filter(r => r !== name) : e.reasons.concat([name]);
  e.decision = e.reasons.length ? 'exclude' : null; save(); render();
}
function exportDecisions(){
  const decisions = [];
  cards.forEach(card => { const s = state[card.dataset.key]; if (s && s.decision) {
    const d = {decision: s.decision};
    d[data.key_name] = Number(card.dataset.key);
    if (data.kind === 'review') { d.reasons = s.reasons; d.note = s.note || ''; }
    decisions.push(d); } });
  const out = {kind: data.kind + '_decisions', run_id: data.run_id, batch: data.batch,
               reviewer: document.getElementById('reviewer').value || 'anonymous',
               exported_at: new Date().toISOString(), num_cards: cards.length, decisions: decisions};
  const text = JSON.stringify(out, null, 1);
  document.getElementById('exportbox').value = text;
  const link = document.createElement('a');
  link.href = URL.createObjectURL(new Blob([text], {type: 'application/json'}));
  link.download = data.kind + '_decisions_' + data.run_id + '_' + data.batch + '.json';
  document.body.appendChild(link); link.click(); link.remove();
  return out;
}
window.reviewPage = {exportDecisions: exportDecisions, state: () => state};
cards.forEach((card, i) => {
  card.addEventListener('click', () => { current = i; render(); });
  card.querySelectorAll('.reasons input').forEach(box => box.addEventListener('change', () => {
    current = i; toggleReason(data.reasons.indexOf(box.value)); }));
  const note = card.querySelector('.note');
  if (note) note.addEventListener('input', () => { entry(card.dataset.key).note = note.value; save(); });
});
document.getElementById('export').addEventListener('click', exportDecisions);
document.addEventListener('keydown', event => {
  const target = event.target;
  if (target.tagName === 'TEXTAREA' || target.tagName === 'INPUT' && target.type === 'text') {
    if (event.key === 'Escape') { target.blur(); event.preventDefault(); }
    return;
  }
  if (event.ctrlKey || event.metaKey || event.altKey) return;
  const key = event.key;
  if (key === 'ArrowRight' || key === 'ArrowDown' || key === 'n') move(1);
  else if (key === 'ArrowLeft' || key === 'ArrowUp' || key === 'p') move(-1);
  else if (key === 'u') { delete state[cards[current].dataset.key]; save(); render(); }
  else if (key === 'e') exportDecisions();
  else if (data.kind === 'cluster' && key === 'k') mark('keep');
  else if (data.kind === 'cluster' && key === 'd') mark('discard');
  else if (data.kind === 'review' && (key === 'a' || key === '0')) mark('keep');
  else if (data.kind === 'review' && key >= '1' && key <= '7') toggleReason(Number(key) - 1);
  else if (data.kind === 'review' && key === 't') { const n = cards[current].querySelector('.note'); n.focus(); }
  else return;
  event.preventDefault();
});
render();
})();
"""


def _page(title: str, help_html: str, cards_html: str, data: dict) -> str:
    data_json = json.dumps(data).replace("</", "<\\/")  # no "</script>" inside the script element
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{_STYLE}</style></head><body>
<header><b>{html.escape(title)}</b> &middot; <span id="progress"></span> &middot; {help_html}
&middot; reviewer <input id="reviewer" type="text" size="10"> <button id="export">export (e)</button></header>
<div id="cards">{cards_html}</div>
<textarea id="exportbox" readonly placeholder="the exported JSON appears here"></textarea>
<script type="application/json" id="page-data">{data_json}</script>
<script>{_SCRIPT}</script></body></html>
"""


def write_cluster_gallery(path: str | os.PathLike, clustering_id: str, clusters: Sequence[dict]) -> Path:
    """The cluster keep/discard page. ``clusters``: dicts with ``cluster``, ``size``, ``mean_distance`` and
    ``groups``: ``{"nearest" | "median" | "farthest": [(caption, data_uri), ...]}``."""
    cards = []
    for cluster in clusters:
        groups = "".join(
            f'<div class="group">{name}</div>' + "".join(
                f'<img src="{uri}" title="{html.escape(caption)}" alt="{html.escape(caption)}">'
                for caption, uri in cluster["groups"].get(name, []))
            for name in ("nearest", "median", "farthest") if cluster["groups"].get(name))
        cards.append(f'<div class="card" data-key="{int(cluster["cluster"])}"><h3>cluster {int(cluster["cluster"])}'
                     f' &middot; {int(cluster["size"])} images &middot; mean distance '
                     f'{cluster["mean_distance"]:.3f} &middot; <span class="status"></span></h3>{groups}</div>')
    help_html = "<kbd>k</kbd> keep <kbd>d</kbd> discard <kbd>u</kbd> clear <kbd>&larr;</kbd><kbd>&rarr;</kbd> move"
    data = {"kind": "cluster", "run_id": clustering_id, "batch": 0, "key_name": "cluster", "reasons": []}
    return atomic_write_text(path, _page(f"Clusters of {clustering_id}", help_html, "".join(cards), data))


def write_review_batch(path: str | os.PathLike, review_id: str, batch: int, items: Sequence[dict]) -> Path:
    """One manual-review page. ``items``: dicts with ``index`` (embedding row), ``caption`` and ``uri``."""
    reasons = "".join(f'<label><input type="checkbox" value="{name}"> {number + 1} {html.escape(label)}</label>'
                      for number, (name, label, _) in enumerate(REASONS))
    cards = "".join(
        f'<div class="card" data-key="{int(item["index"])}"><h3>{html.escape(item["caption"])} &middot; '
        f'<span class="status"></span></h3><img src="{item["uri"]}" alt="{html.escape(item["caption"])}">'
        f'<div class="reasons">{reasons}</div><textarea class="note" rows="1" placeholder="note (t)"></textarea></div>'
        for item in items)
    help_html = ("<kbd>a</kbd> accept <kbd>1</kbd>-<kbd>7</kbd> reasons <kbd>t</kbd> note <kbd>u</kbd> clear "
                 "<kbd>&larr;</kbd><kbd>&rarr;</kbd> move")
    data = {"kind": "review", "run_id": review_id, "batch": int(batch), "key_name": "index",
            "reasons": list(REASON_NAMES)}
    return atomic_write_text(path, _page(f"Review {review_id} batch {batch}", help_html, cards, data))


# --- import -----------------------------------------------------------------------------------------------------
def _read_export(path: str | os.PathLike, kind: str, run_id: str, what: str) -> dict:
    try:
        with open(path, encoding="utf-8") as handle:
            export = json.load(handle)
    except (OSError, json.JSONDecodeError) as error:
        raise DecisionError(f"{path}: cannot read decisions: {error}") from None
    if not isinstance(export, dict) or export.get("kind") != f"{kind}_decisions":
        raise DecisionError(f"{path}: not a {kind} decisions export (kind {export.get('kind')!r})"
                            if isinstance(export, dict) else f"{path}: not a decisions export")
    if export.get("run_id") != run_id:
        raise DecisionError(f"{path}: decisions were made for {what} {export.get('run_id')!r}, not for "
                            f"{run_id!r}; they cannot be applied to another run (re-review this one's gallery)")
    if not isinstance(export.get("decisions"), list):
        raise DecisionError(f"{path}: field 'decisions' must be a list")
    return export


def import_cluster_decisions(export_path: str | os.PathLike, clustering: dict, log_path: str | os.PathLike) -> int:
    """Check an exported cluster gallery file against ``clustering`` and append its decisions to ``log_path``;
    returns how many were appended."""
    clustering_id = clustering["clustering_id"]
    export = _read_export(export_path, "cluster", clustering_id, "clustering")
    num_clusters = clustering["num_clusters"]
    records = []
    for position, decision in enumerate(export["decisions"]):
        cluster = decision.get("cluster")
        if not isinstance(cluster, int) or not 0 <= cluster < num_clusters:
            raise DecisionError(f"{export_path}: decisions[{position}].cluster = {cluster!r} is not a cluster of "
                                f"{clustering_id} (0..{num_clusters - 1})")
        if decision.get("decision") not in ("keep", "discard"):
            raise DecisionError(f"{export_path}: decisions[{position}].decision = {decision.get('decision')!r}; "
                                f"expected 'keep' or 'discard'")
        records.append({"clustering_id": clustering_id, "cluster": cluster, "decision": decision["decision"],
                        "reviewer": export.get("reviewer"), "exported_at": export.get("exported_at"),
                        "source": str(export_path), "imported_at": _now()})
    for record in records:
        append_jsonl(log_path, record)
    return len(records)


def import_review_decisions(export_path: str | os.PathLike, review_id: str, valid_indices: set[int],
                            log_path: str | os.PathLike) -> int:
    """Check an exported review batch against ``review_id`` and append its decisions to ``log_path``."""
    export = _read_export(export_path, "review", review_id, "review run")
    records = []
    for position, decision in enumerate(export["decisions"]):
        index = decision.get("index")
        if not isinstance(index, int) or index not in valid_indices:
            raise DecisionError(f"{export_path}: decisions[{position}].index = {index!r} is not an image of review "
                                f"{review_id}")
        reasons = decision.get("reasons") or []
        unknown = [r for r in reasons if r not in REASON_NAMES]
        if unknown or decision.get("decision") not in ("keep", "exclude") or (decision["decision"] == "exclude"
                                                                              and not reasons):
            raise DecisionError(f"{export_path}: decisions[{position}]: decision {decision.get('decision')!r} with "
                                f"reasons {reasons!r}; expected 'keep', or 'exclude' with reasons from {REASON_NAMES}")
        records.append({"review_id": review_id, "batch": export.get("batch"), "index": index,
                        "decision": decision["decision"], "reasons": list(reasons), "note": decision.get("note", ""),
                        "reviewer": export.get("reviewer"), "exported_at": export.get("exported_at"),
                        "source": str(export_path), "imported_at": _now()})
    for record in records:
        append_jsonl(log_path, record)
    return len(records)


def read_decision_log(log_path: str | os.PathLike, id_field: str, run_id: str, key_field: str) -> dict[int, dict]:
    """The latest decision per key (``cluster`` or ``index``) in a JSON-lines log; a line of another run is
    refused."""
    latest: dict[int, dict] = {}
    path = Path(log_path)
    if not path.exists():
        return latest
    with open(path, encoding="utf-8") as handle:
        for number, line in enumerate(handle, 1):
            if not line.strip():
                continue
            record = json.loads(line)
            if record.get(id_field) != run_id:
                raise DecisionError(f"{path}:{number}: a decision for {id_field} {record.get(id_field)!r} in the "
                                    f"log of {run_id!r}; this log mixes runs")
            latest[int(record[key_field])] = record
    return latest


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")

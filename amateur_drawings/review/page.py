"""The review page: cards (one per image or cluster) plus one script that handles keys, marks and the export.

Keys on every page: arrows (or ``n``/``p``) move, ``u`` clears the current card, ``e`` exports, ``t`` focuses the
note when the page has notes. A :class:`PageSpec` adds the page's own keys:

- ``decisions``: a key sets the card's decision and moves on (``k`` keep / ``d`` discard);
- ``reasons``: a number key toggles its reason and moves on, like a decision key (Shift + the number toggles it
  and stays, for a second reason); a card with a reason gets ``reason_decision`` (``exclude``);
- ``stages``: number keys toggle a stage between fail and pass; ``pass_key`` (``a``) marks every unmarked stage
  pass and moves on; the card's decision is ``pass`` when every stage passes, ``fail`` when one fails.

Marks survive a reload (``localStorage``, keyed by kind, run and batch). The export is a JSON file, downloaded and
shown in the page, ``{"kind": "<kind>_decisions", "run_id", "batch", "reviewer", "exported_at", "decisions"}``
(plus ``files_fingerprint`` when the spec has one).
"""

from __future__ import annotations

import base64
import html
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Iterable, Iterator

import cv2
import numpy as np

from amateur_drawings.images.jpeg import encode_jpeg
from amateur_drawings.util.fileio import atomic_path
from amateur_drawings.viz.webpage import page_head


@dataclass(frozen=True)
class Choice:
    """A key and what it marks: a decision value, a reason name or a stage name."""

    key: str
    name: str
    label: str = ""


@dataclass(frozen=True)
class PageSpec:
    kind: str
    run_id: str
    key_name: str
    batch: int = 0
    decisions: tuple[Choice, ...] = ()
    reasons: tuple[Choice, ...] = ()
    reason_decision: str = "exclude"
    stages: tuple[Choice, ...] = ()
    pass_key: str = "a"
    note: bool = False
    #: The reviewed dataset's fingerprint (file names and sizes); the export carries it, and the import checks it.
    files_fingerprint: str = ""

    def __post_init__(self):
        keys = [c.key for c in self.decisions + self.reasons + self.stages] + ([self.pass_key] if self.stages else [])
        reserved = {"e", "u", "n", "p"} | ({"t"} if self.note else set())
        clash = sorted({k for k in keys if keys.count(k) > 1 or k in reserved})
        if clash:
            raise ValueError(f"review page {self.kind!r}: keys {clash} are used twice or reserved (e, u, n, p, t)")


@dataclass(frozen=True)
class Card:
    """One card: ``key`` is the integer the decisions are keyed by (image id, cluster, row)."""

    key: int
    heading: str
    body_html: str
    info: dict = field(default_factory=dict)


def thumbnail_data_uri(image: np.ndarray, size_px: int, quality: int = 80) -> str:
    """An RGB uint8 image shrunk to fit ``size_px`` as a ``data:image/jpeg;base64`` URI."""
    height, width = image.shape[:2]
    factor = min(1.0, size_px / max(height, width))
    if factor < 1:
        image = cv2.resize(image, (max(1, round(width * factor)), max(1, round(height * factor))),
                           interpolation=cv2.INTER_AREA)
    return "data:image/jpeg;base64," + base64.b64encode(encode_jpeg(image, quality)).decode("ascii")


_STYLE = """
body{font-family:system-ui,sans-serif;margin:0;background:#eee}
header{position:sticky;top:0;background:#222;color:#eee;padding:8px 12px;z-index:2;font-size:14px}
header kbd{background:#444;border-radius:3px;padding:0 4px}
#cards{display:flex;flex-wrap:wrap;gap:10px;padding:10px}
.card{background:#fff;border:3px solid #ccc;border-radius:6px;padding:6px;max-width:760px}
.card.current{border-color:#1f6feb;box-shadow:0 0 0 3px #1f6feb55}
.card.keep,.card.pass,.card.accept{background:#e6ffe6}
.card.discard,.card.exclude,.card.fail,.card.reject{background:#ffe6e6}
.card h3{margin:2px 0 4px;font-size:14px}.card img{margin:1px;vertical-align:top}
.group{font-size:11px;color:#555;margin-top:3px}.info{font-size:11px;color:#555}
.reasons label,.stages label{display:inline-block;font-size:12px;margin-right:8px}
.stage.pass{color:#176f2c}.stage.fail{color:#b3261e;font-weight:bold}
.note{width:95%;font-size:12px}
#exportbox{width:98%;height:120px;font-family:monospace;font-size:11px;margin:10px}
"""

_SCRIPT = r"""
(function(){
const data = JSON.parse(document.getElementById('page-data').textContent);
const storeKey = 'amateur-drawings:' + data.kind + ':' + data.run_id + ':' + data.batch;
let state = {};
try { state = JSON.parse(localStorage.getItem(storeKey) || '{}'); } catch (e) { state = {}; }
const cards = Array.from(document.querySelectorAll('.card'));
const stageNames = data.stages.map(s => s.name);
let current = 0;
function save(){ try { localStorage.setItem(storeKey, JSON.stringify(state)); } catch (e) {} }
function blank(){ return {decision:null, reasons:[], stages:{}, note:''}; }
function entry(key){ if(!state[key]) state[key] = blank(); const e = state[key]; e.stages = e.stages || {}; return e; }
function stageDecision(e){
  const marks = stageNames.map(n => e.stages[n]);
  if (marks.includes('fail') && marks.every(m => m)) return 'fail';
  if (marks.every(m => m === 'pass')) return 'pass';
  return null;
}
function statusText(s){
  let text = s.decision || 'undecided';
  if (s.reasons.length) text += ' (' + s.reasons.join(', ') + ')';
  return text;
}
function render(){
  cards.forEach((card, i) => {
    const s = state[card.dataset.key] || blank();
    card.classList.toggle('current', i === current);
    card.classList.remove('keep','discard','exclude','pass','fail','accept','reject');
    data.decisions.forEach(d => card.classList.remove(d.name));
    if (s.decision) card.classList.add(s.decision);
    card.querySelector('.status').textContent = statusText(s);
    card.querySelectorAll('.reasons input').forEach(box => { box.checked = s.reasons.includes(box.value); });
    card.querySelectorAll('.stage').forEach(el => {
      const mark = (s.stages || {})[el.dataset.stage];
      el.classList.remove('pass','fail'); if (mark) el.classList.add(mark);
      el.querySelector('.mark').textContent = mark || '?';
    });
    const note = card.querySelector('.note'); if (note && document.activeElement !== note) note.value = s.note || '';
  });
  const decided = cards.filter(c => state[c.dataset.key] && state[c.dataset.key].decision).length;
  document.getElementById('progress').textContent = decided + ' / ' + cards.length + ' decided';
}
function move(delta){ current = Math.max(0, Math.min(cards.length - 1, current + delta)); render(); cards[current].scrollIntoView({block:'nearest'}); }
function mark(decision){ const e = entry(cards[current].dataset.key); e.decision = decision; e.reasons = []; save(); move(1); render(); }
function toggleReason(index, advance){
  const reason = data.reasons[index]; if (!reason) return;
  const e = entry(cards[current].dataset.key);
  e.reasons = e.reasons.includes(reason.name) ? e.reasons.filter(r => r !== reason.name) : e.reasons.concat([reason.name]);
  e.decision = e.reasons.length ? data.reason_decision : null; save();
  if (advance) move(1); render();
}
function toggleStage(index){
  const stage = data.stages[index]; if (!stage) return;
  const e = entry(cards[current].dataset.key);
  e.stages[stage.name] = e.stages[stage.name] === 'fail' ? 'pass' : 'fail';
  e.decision = stageDecision(e); save(); render();
}
function passRemaining(){
  const e = entry(cards[current].dataset.key);
  stageNames.forEach(n => { if (!e.stages[n]) e.stages[n] = 'pass'; });
  e.decision = stageDecision(e); save(); move(1); render();
}
function exportDecisions(){
  const decisions = [];
  cards.forEach(card => { const s = state[card.dataset.key]; if (s && s.decision) {
    const d = {decision: s.decision};
    d[data.key_name] = Number(card.dataset.key);
    if (data.reasons.length) d.reasons = s.reasons;
    if (data.stages.length) d.stages = s.stages;
    if (data.note) d.note = s.note || '';
    decisions.push(d); } });
  const out = {kind: data.kind + '_decisions', run_id: data.run_id, batch: data.batch,
               reviewer: document.getElementById('reviewer').value || 'anonymous',
               exported_at: new Date().toISOString(), num_cards: cards.length, decisions: decisions};
  if (data.files_fingerprint) out.files_fingerprint = data.files_fingerprint;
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
    current = i; toggleReason(data.reasons.findIndex(r => r.name === box.value)); }));
  card.querySelectorAll('.stage').forEach(el => el.addEventListener('click', event => {
    current = i; toggleStage(stageNames.indexOf(el.dataset.stage)); event.stopPropagation(); }));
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
  const decision = data.decisions.find(d => d.key === key);
  // Shift + a number key: the reason of that number, staying on the card (event.key is then '!', '@', ...)
  const shifted = event.shiftKey && /^Digit[0-9]$/.test(event.code) ? event.code.slice(5) : null;
  const reason = data.reasons.findIndex(r => r.key === (shifted || key));
  const stage = data.stages.findIndex(s => s.key === key);
  if (key === 'ArrowRight' || key === 'ArrowDown' || key === 'n') move(1);
  else if (key === 'ArrowLeft' || key === 'ArrowUp' || key === 'p') move(-1);
  else if (key === 'u') { delete state[cards[current].dataset.key]; save(); render(); }
  else if (key === 'e') exportDecisions();
  else if (decision) mark(decision.name);
  else if (reason >= 0) toggleReason(reason, !shifted);
  else if (stage >= 0) toggleStage(stage);
  else if (data.stages.length && key === data.pass_key) passRemaining();
  else if (data.note && key === 't') { const n = cards[current].querySelector('.note'); if (n) n.focus(); }
  else return;
  event.preventDefault();
});
render();
})();
"""


def _kbd(key: str) -> str:
    return f"<kbd>{html.escape(key)}</kbd>"


def _help(spec: PageSpec) -> str:
    parts = [f"{_kbd(c.key)} {html.escape(c.label or c.name)}" for c in spec.decisions]
    if spec.reasons:
        parts.append(f"{_kbd(spec.reasons[0].key)}-{_kbd(spec.reasons[-1].key)} reason and next "
                 f"({_kbd('Shift')}+number: another reason, same card)")
    if spec.stages:
        parts.append(" ".join(f"{_kbd(c.key)} {html.escape(c.label or c.name)}" for c in spec.stages)
                     + " toggle fail/pass")
        parts.append(f"{_kbd(spec.pass_key)} rest pass")
    if spec.note:
        parts.append(f"{_kbd('t')} note")
    parts.append(f"{_kbd('u')} clear {_kbd('←')}{_kbd('→')} move {_kbd('e')} export")
    return " ".join(parts)


def _card_html(card: Card, spec: PageSpec) -> str:
    controls = ""
    if spec.reasons:
        controls += '<div class="reasons">' + "".join(
            f'<label><input type="checkbox" value="{html.escape(c.name)}"> {html.escape(c.key)} '
            f'{html.escape(c.label or c.name)}</label>' for c in spec.reasons) + "</div>"
    if spec.stages:
        controls += '<div class="stages">' + "".join(
            f'<span class="stage" data-stage="{html.escape(c.name)}">{html.escape(c.key)} '
            f'{html.escape(c.label or c.name)}: <b class="mark">?</b></span> ' for c in spec.stages) + "</div>"
    if spec.note:
        controls += '<textarea class="note" rows="1" placeholder="note (t)"></textarea>'
    info = ""
    if card.info:
        info = '<div class="info">' + " &middot; ".join(
            f"{html.escape(str(k))}: {html.escape(str(v))}" for k, v in card.info.items()) + "</div>"
    return (f'<div class="card" data-key="{int(card.key)}"><h3>{html.escape(card.heading)} &middot; '
            f'<span class="status"></span></h3>{card.body_html}{info}{controls}</div>')


def _spec_data(spec: PageSpec) -> dict:
    def choices(items):
        return [{"key": c.key, "name": c.name} for c in items]
    return {"kind": spec.kind, "run_id": spec.run_id, "batch": int(spec.batch), "key_name": spec.key_name,
            "decisions": choices(spec.decisions), "reasons": choices(spec.reasons),
            "reason_decision": spec.reason_decision, "stages": choices(spec.stages), "pass_key": spec.pass_key,
            "note": spec.note, "files_fingerprint": spec.files_fingerprint}


def _page_parts(title: str, spec: PageSpec, cards: Iterable[Card], intro_html: str = "") -> Iterator[str]:
    """The page's text in pieces: the head, one piece per card, the tail."""
    data_json = json.dumps(_spec_data(spec)).replace("</", "<\\/")  # no "</script>" inside the script element
    # The CSP allows exactly _SCRIPT (by its hash): an event handler or script planted in data never runs.
    yield f"""<!DOCTYPE html>
<html lang="en">{page_head(title, _STYLE, scripts=[_SCRIPT])}<body>
<header><b>{html.escape(title)}</b> &middot; <span id="progress"></span> &middot; {_help(spec)}
&middot; reviewer <input id="reviewer" type="text" size="10"> <button id="export">export (e)</button></header>
{intro_html}<div id="cards">"""
    for card in cards:
        yield _card_html(card, spec)
    yield f"""</div>
<textarea id="exportbox" readonly placeholder="the exported JSON appears here"></textarea>
<script type="application/json" id="page-data">{data_json}</script>
<script>{_SCRIPT}</script></body></html>
"""


def write_review_page(path: str | os.PathLike, title: str, spec: PageSpec, cards: Iterable[Card],
                      intro_html: str = "") -> Path:
    """Write one self-contained review page atomically, card by card: ``cards`` may be a generator (memory then
    holds one card's images, not the page's)."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as handle:
            for part in _page_parts(title, spec, cards, intro_html):
                handle.write(part)
            handle.flush()
            os.fsync(handle.fileno())
    return Path(path)

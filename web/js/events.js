// The event list: faults, state changes, sessions, operator actions; filterable by kind,
// severity and text. Newest first.

import { fmtDateTime, plainReason } from './format.js';

const SEVERITY_RANK = { debug: 0, info: 1, notice: 1, warning: 2, warn: 2, error: 3, critical: 4, fault: 3 };
const SEVERITY_MARK = { warning: '⚠', warn: '⚠', error: '✖', critical: '✖', fault: '✖' };
// The kinds pad_service logs (pad_service/service.py); others appear as they arrive.
const KNOWN_KINDS = ['fault', 'faults', 'state', 'session', 'control'];
const KIND_LABELS = { fault: 'faults', faults: 'fault clears', state: 'state changes', session: 'sessions', control: 'operator actions' };
const MAX_EVENTS = 1000;

export function severityRank(sev) {
  return SEVERITY_RANK[String(sev ?? 'info').toLowerCase()] ?? 1;
}

export class EventList {
  // describe(message) -> the text shown (plain words, marker names); the raw message is the tooltip
  constructor({ tbody, kindBox, severity, text, count, describe = plainReason }) {
    this.describe = describe;
    this.tbody = tbody;
    this.kindBox = kindBox;
    this.severity = severity;
    this.text = text;
    this.count = count;
    this.events = new Map();
    this.kinds = new Map(); // kind -> checkbox
    for (const k of KNOWN_KINDS) this._ensureKind(k);
    severity.addEventListener('change', () => this.render());
    text.addEventListener('input', () => this.render());
  }

  get lastId() {
    let max = 0;
    for (const id of this.events.keys()) if (typeof id === 'number' && id > max) max = id;
    return max;
  }

  _ensureKind(kind) {
    if (this.kinds.has(kind)) return;
    const label = document.createElement('label');
    const box = document.createElement('input');
    box.type = 'checkbox';
    box.checked = true;
    box.value = kind;
    box.id = `kind-${kind.replace(/[^\w-]/g, '_')}`;
    box.addEventListener('change', () => this.render());
    label.append(box, ` ${KIND_LABELS[kind] ?? kind}`);
    this.kindBox.append(label);
    this.kinds.set(kind, box);
  }

  add(events) {
    for (const ev of events) {
      if (!ev || typeof ev !== 'object') continue;
      const id = ev.id ?? `${ev.stamp_s}-${ev.kind}-${ev.message}`;
      this.events.set(id, ev);
      if (ev.kind) this._ensureKind(String(ev.kind));
    }
    if (this.events.size > MAX_EVENTS) {
      const sorted = [...this.events.entries()].sort((a, b) => (a[1].stamp_s ?? 0) - (b[1].stamp_s ?? 0));
      for (const [id] of sorted.slice(0, this.events.size - MAX_EVENTS)) this.events.delete(id);
    }
    this.render();
  }

  visible() {
    const minRank = this.severity.value ? severityRank(this.severity.value) : -1;
    const needle = this.text.value.trim().toLowerCase();
    return [...this.events.values()]
      .filter((ev) => this.kinds.get(String(ev.kind))?.checked ?? true)
      .filter((ev) => severityRank(ev.severity) >= minRank)
      .filter((ev) => !needle || `${ev.kind} ${ev.message} ${JSON.stringify(ev.data ?? {})}`.toLowerCase().includes(needle))
      .sort((a, b) => (b.stamp_s ?? 0) - (a.stamp_s ?? 0) || (b.id ?? 0) - (a.id ?? 0));
  }

  render() {
    const rows = this.visible();
    this.count.textContent = `${rows.length} of ${this.events.size} shown`;
    const frag = document.createDocumentFragment();
    for (const ev of rows.slice(0, 300)) {
      const tr = document.createElement('tr');
      const sev = String(ev.severity ?? 'info').toLowerCase();
      tr.className = `sev-${sev}`;
      tr.dataset.kind = ev.kind ?? '';
      const cells = [fmtDateTime(ev.stamp_s), KIND_LABELS[ev.kind] ?? ev.kind ?? '', `${SEVERITY_MARK[sev] ?? ''} ${sev}`.trim(), this.describe(ev.message ?? '')];
      for (const c of cells) {
        const td = document.createElement('td');
        td.textContent = c;
        tr.append(td);
      }
      if (ev.message && this.describe(ev.message) !== ev.message) tr.lastChild.title = ev.message;
      frag.append(tr);
    }
    if (!rows.length) {
      const tr = document.createElement('tr');
      const td = document.createElement('td');
      td.colSpan = 4;
      td.className = 'muted';
      td.textContent = this.events.size ? 'no event matches the filter' : 'no events yet';
      tr.append(td);
      frag.append(tr);
    }
    this.tbody.replaceChildren(frag);
  }
}

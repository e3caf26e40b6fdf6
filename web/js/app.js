// The pad operator dashboard: wires the API, the live feed and the panels together.
//
// Data flow: on open (and after every reconnect) GET info, status, events, telemetry, session;
// then the WebSocket /api/live pushes every status and event. The page never claims READY on
// old data: a status older than STALE_AFTER_S, or a lost connection, shows as STALE.

import { PadApi, LiveFeed } from './api.js';
import { History, KEEP_S, normaliseRow, sampleFromStatus } from './history.js';
import { TimeChart } from './charts.js';
import { EventList } from './events.js';
import { Operator } from './operator.js';
import { renderPad, renderLegend } from './paddraw.js';
import {
  SERIES_COLOURS, SERIES_DASHES, crossCheck, contrastWord, faultWords, fmt, fmtAge, fmtClock, fmtDuration,
  fmtLatLon, fmtSigned, isNum, markerClass, markerName, plainReason, signedTarget, contrastFraction, stateInfo,
} from './format.js';

export const STALE_AFTER_S = 5;
// The service pushes a status at >= 2 Hz; this long without any message means the connection
// is dead even if the socket never closed.
export const LIVE_SILENCE_S = 8;
// The vehicle publishes its state at ~5 Hz: older than this it is drawn faded ("last seen"),
// and older than VEHICLE_GONE_S not at all.
export const VEHICLE_FRESH_S = 2;
export const VEHICLE_GONE_S = 30;

const $ = (id) => document.getElementById(id);
const api = new PadApi('');
const history = new History();
const state = {
  info: null,
  status: null,
  statusAt: null, // performance.now() when the last status arrived
  connected: false,
  disconnect: null,
  sessionsFetchedFor: undefined,
  vehicle: null, // the session holder's own state (/api/session current.vehicle, live "vehicle")
  vehicleAt: null, // performance.now() when it arrived
};

const charts = {
  temp: new TimeChart($('chart-temp'), { unit: '°C', minSpan: 4 }),
  contrast: new TimeChart($('chart-contrast'), { unit: 'K', minSpan: 4, includeZero: true }),
  power: new TimeChart($('chart-power'), { unit: 'W', minSpan: 2, includeZero: true }),
};

const events = new EventList({
  tbody: $('event-rows'), kindBox: $('kind-filters'), severity: $('severity-filter'), text: $('text-filter'), count: $('event-count'),
  describe: (message) => withMarkerNames(plainReason(message)),
});

const operator = new Operator({
  api, form: $('login-form'), input: $('token-input'), nameInput: $('name-input'), loginResult: $('login-result'), slot: $('controls-slot'),
  template: $('controls-template'), result: $('control-result'), dialog: $('confirm-dialog'),
  getStatus: () => state.status,
  onAction: () => { refreshEvents(); },
});

function markerInfo(id) {
  return state.info?.markers?.find((m) => m.marker_id === id);
}

function markerLabel(id) {
  const m = markerInfo(id);
  return m ? markerName(m) : `Marker ${id}`;
}

// "marker 1" in the service's words -> "Blob 1", the name the tiles and the drawing use
function withMarkerNames(text) {
  return text.replace(/\bmarker (\d+)\b/g, (whole, id) => (markerInfo(Number(id)) ? markerLabel(Number(id)) : whole));
}

function statusAgeS() {
  return state.statusAt === null ? null : (performance.now() - state.statusAt) / 1000;
}

// ---------------------------------------------------------------------------------------------
// header and readiness

function renderHeader() {
  const info = state.info;
  if (!info) return;
  $('pad-name').textContent = info.name;
  $('pad-id').textContent = info.pad_id;
  const s = info.site;
  $('pad-site').textContent = s
    ? `${fmtLatLon(s.lat_deg, s.lon_deg)} · ${fmt(s.alt_m, 0, 'm')} · pad north ${fmt(s.heading_deg, 0, '°')} from true north · ${info.size_x_m} × ${info.size_y_m} m`
    : '';
  const fw = state.status?.firmware_version ?? info.firmware_version;
  $('fw-version').textContent = fw ? `firmware ${fw}` : '';
}

function shownState() {
  const st = state.status;
  if (!st) return { state: null, reasons: [] };
  const age = statusAgeS();
  const lost = 'Unknown — the dashboard has no live data from the pad. Do not rely on this pad until it is back.';
  if (!state.connected) {
    return { state: 'STALE', answer: lost, reasons: [`The dashboard lost its connection to the pad service; the last state it reported was ${st.state}.`] };
  }
  if (age !== null && age > STALE_AFTER_S) {
    return { state: 'STALE', answer: lost, reasons: [`No status from the pad for ${fmtDuration(age)}; the last state it reported was ${st.state}.`] };
  }
  const raw = st.reasons ?? [];
  const reasons = raw.map((r) => withMarkerNames(plainReason(r)));
  for (const f of st.faults ?? []) {
    if (!raw.some((r) => r.toLowerCase().includes(String(f).toLowerCase()))) reasons.push(`Fault: ${faultWords(f)}.`);
  }
  return { state: st.state, reasons };
}

// The holder's state, if it belongs to the session the pad reports now and is not too old:
// {v, ageS} or null.
function currentVehicle() {
  const v = state.vehicle;
  const sess = state.status?.session;
  if (!v || !sess || v.session_id !== sess.session_id || v.vehicle_id !== sess.vehicle_id || state.vehicleAt === null) return null;
  const ageS = (isNum(v.age_s) ? v.age_s : 0) + (performance.now() - state.vehicleAt) / 1000;
  return ageS > VEHICLE_GONE_S ? null : { v, ageS };
}

// "uav-01 (landing, 0.9 m, 12 s left)": who holds the pad, its height (its own state if fresh,
// else its last phase hint) and what is left of its lease.
function sessionWords(sess) {
  const cv = currentVehicle();
  const h = cv && cv.ageS <= VEHICLE_FRESH_S && isNum(cv.v.height_m) ? cv.v.height_m : sess.height_m;
  const nowS = (state.status?.stamp_s ?? Date.now() / 1000) + (statusAgeS() ?? 0);
  const left = isNum(sess.expires_s) ? sess.expires_s - nowS : null;
  const parts = [sess.intent, isNum(h) ? fmt(h, 1, 'm') : null,
    isNum(left) ? (left > 0 ? `${fmtDuration(left)} left` : 'lease ending') : null].filter(Boolean);
  return `${sess.vehicle_id} (${parts.join(', ')})`;
}

// The top card's answer: a READY pad is FREE, or RESERVED for the vehicle holding its session;
// the other states (warming, degraded, fault, off, stale) keep their own word.
function availability(s) {
  const sess = state.status?.session;
  if (s === 'READY') {
    return sess
      ? { word: 'RESERVED', avail: 'reserved', cls: 'warn', icon: '◆',
          answer: `Reserved for ${sessionWords(sess)} — only that vehicle may land now.` }
      : { word: 'FREE', avail: 'free', cls: 'ok', icon: '✔', answer: 'Yes — the pad is ready and no vehicle holds it.' };
  }
  return { word: s, avail: s === 'STALE' ? '' : sess ? 'reserved' : 'free' };
}

function renderReadiness() {
  const { state: s, reasons, answer } = shownState();
  const box = $('state');
  if (!s) return;
  const si = { ...stateInfo(s), ...availability(s) };
  const said = answer ?? si.answer;
  if (box.dataset.state && (box.dataset.state !== s || $('state-word').textContent !== si.word)) {
    $('announce').textContent = `Pad state now ${si.word}. ${said}`;
  }
  box.className = `state ${si.cls}`;
  box.dataset.state = s;
  box.dataset.availability = si.avail;
  // the tab title carries the answer too, for an operator with several pads open
  if (state.info) document.title = `${si.icon} ${si.word} — ${state.info.name} (${state.info.pad_id})`;
  $('state-icon').textContent = si.icon;
  $('state-word').textContent = si.word;
  $('state-answer').textContent = said;
  const sess = state.status?.session;
  // a pad that is not ready may still be held: say by whom (not on stale data)
  $('state-session').textContent = sess && s !== 'READY' && s !== 'STALE' ? `Session: held by ${sessionWords(sess)}.` : '';
  document.body.classList.toggle('data-stale', s === 'STALE' && answer !== undefined);
  const st = state.status;
  $('state-eta').textContent = s === 'WARMING' && isNum(st?.time_to_ready_s)
    ? `Estimated time to ready: about ${fmtDuration(st.time_to_ready_s)}.`
    : s === 'READY' ? `All required markers hold their contrast.` : '';
  const ul = $('reasons');
  ul.replaceChildren(...reasons.map((r) => { const li = document.createElement('li'); li.textContent = r; return li; }));
}

function renderFaultBanner() {
  const st = state.status;
  const faults = [...new Set([...(st?.faults ?? []), ...(st?.markers ?? []).flatMap((m) => (m.faults ?? []).map((f) => `${f}@${m.marker_id}`))])];
  const banner = $('fault-banner');
  const active = st && (st.state === 'FAULT' || faults.length > 0);
  banner.hidden = !active;
  if (!active) return;
  const global = (st.faults ?? []).map(faultWords);
  const perMarker = (st.markers ?? []).filter((m) => m.faults?.length).map((m) => `${markerLabel(m.marker_id)}: ${m.faults.map(faultWords).join(', ')}`);
  const parts = [...new Set([...perMarker, ...global.filter((g) => !perMarker.some((p) => p.includes(g)))])];
  $('fault-banner-text').textContent = (parts.length ? parts.join('; ') : 'the firmware reports a fault') +
    (operator.token ? ' — use “Clear latched faults” once the cause is fixed.' : ' — an operator must clear it after fixing the cause.');
}

function renderConnection() {
  const tag = $('conn-state');
  tag.dataset.connected = String(state.connected);
  tag.className = `tag ${state.connected ? 'ok' : 'bad'}`;
  tag.textContent = state.connected ? '● live' : '✖ offline';
  $('conn-banner').hidden = state.connected;
  if (!state.connected && state.disconnect) {
    const d = state.disconnect;
    $('conn-banner-detail').textContent = `Reconnecting automatically (attempt ${d.attempt}, next try in ${(d.delayMs / 1000).toFixed(1)} s).`;
  }
}

function renderAge() {
  const age = statusAgeS();
  const st = state.status;
  $('status-age').textContent = st ? `${fmtAge(age)} (pad clock ${fmtClock(st.stamp_s)}, #${st.seq})` : 'no update yet';
}

// ---------------------------------------------------------------------------------------------
// markers and power

function renderTiles() {
  const st = state.status;
  const wrap = $('marker-tiles');
  const ids = state.info?.markers?.map((m) => m.marker_id) ?? st?.markers?.map((m) => m.marker_id) ?? [];
  const byId = new Map((st?.markers ?? []).map((m) => [m.marker_id, m]));
  const tiles = ids.map((id) => {
    const ms = byId.get(id);
    const mi = markerInfo(id);
    const cls = markerClass(ms);
    const div = document.createElement('article');
    div.className = `tile ${cls}`;
    div.dataset.markerId = id;
    const h = document.createElement('h3');
    const name = document.createElement('span');
    name.textContent = `${markerLabel(id)}`;
    const tag = document.createElement('span');
    tag.className = `tag ${cls}`;
    tag.textContent = contrastWord(ms);
    h.append(name, tag);
    const dl = document.createElement('dl');
    const target = signedTarget(ms);
    const frac = contrastFraction(ms);
    const polarity = ms?.polarity ?? mi?.polarity;
    const rows = [
      ['kind', mi ? `${mi.kind}${mi.kind === 'aruco' ? ` ${mi.aruco_dictionary ?? ''} #${mi.aruco_id ?? ''}` : ''}, ${(mi.size_m * 100).toFixed(0)} cm` : '–'],
      ['drive', polarity === 'cold' ? '❄ cold (cooled below the ground)' : polarity === 'hot' ? '♨ hot (heated above the ground)' : '–'],
      ['face', fmt(ms?.face_temp_c, 1, '°C')],
      ['sink', fmt(ms?.sink_temp_c, 1, '°C')],
      ['contrast', `${fmtSigned(ms?.contrast_k, 1, 'K')} of ${fmtSigned(target, 1, 'K')}`],
      ['duty', isNum(ms?.duty_permille) ? `${(ms.duty_permille / 10).toFixed(1)} %` : '–'],
      ['power', fmt(ms?.power_w, 2, 'W')],
    ];
    for (const [k, v] of rows) {
      const dt = document.createElement('dt'); dt.textContent = k;
      const dd = document.createElement('dd'); dd.textContent = v;
      if (k === 'contrast') {
        const bar = document.createElement('div');
        bar.className = 'bar';
        bar.setAttribute('aria-hidden', 'true');
        const fill = document.createElement('span');
        fill.style.width = `${(frac * 100).toFixed(0)}%`;
        bar.append(fill);
        dd.append(bar);
      }
      dl.append(dt, dd);
    }
    div.append(h, dl);
    if (ms?.faults?.length) {
      const p = document.createElement('p');
      p.className = 'faults';
      p.textContent = `✖ ${ms.faults.map(faultWords).join('; ')}`;
      div.append(p);
    }
    if (ms && !ms.enabled) {
      const p = document.createElement('p');
      p.className = 'small muted';
      p.textContent = 'channel disabled';
      div.append(p);
    }
    return div;
  });
  wrap.replaceChildren(...tiles);
}

function renderPower() {
  const st = state.status;
  if (!st) return;
  const budget = isNum(st.budget_w) ? st.budget_w : state.info?.power_budget_w ?? 10;
  const total = st.total_power_w;
  const el = $('power-total');
  el.textContent = fmt(total, 2, 'W');
  el.dataset.totalW = String(total);
  el.dataset.budgetW = String(budget);
  $('power-budget').textContent = fmt(budget, 1, 'W');
  const scaleMax = Math.max(budget, 10);
  $('gauge-max').textContent = fmt(scaleMax, 0, 'W');
  const gauge = $('power-gauge');
  gauge.setAttribute('aria-valuemax', String(scaleMax));
  gauge.setAttribute('aria-valuenow', String(total));
  gauge.setAttribute('aria-valuetext', `${fmt(total, 2, 'W')} of ${fmt(budget, 1, 'W')} budget`);
  gauge.querySelector('.gauge-budget').style.left = `calc(${(budget / scaleMax) * 100}% - 2px)`;
  gauge.querySelector('.gauge-budget').style.right = 'auto';
  const segs = (st.markers ?? []).map((m, i) => {
    const d = document.createElement('div');
    d.style.width = `${Math.max(0, (m.power_w / scaleMax) * 100)}%`;
    d.style.background = SERIES_COLOURS[i % SERIES_COLOURS.length];
    d.title = `${markerLabel(m.marker_id)}: ${fmt(m.power_w, 2, 'W')}`;
    return d;
  });
  $('power-segments').replaceChildren(...segs);
  const rows = (st.markers ?? []).map((m, i) => {
    const tr = document.createElement('tr');
    const share = isNum(total) && total > 0 ? (m.power_w / total) * 100 : 0;
    const cells = [markerLabel(m.marker_id), fmt(m.power_w, 2, 'W'), `${share.toFixed(0)} %`, isNum(m.duty_permille) ? `${(m.duty_permille / 10).toFixed(0)} %` : '–'];
    cells.forEach((c, k) => {
      const td = document.createElement('td');
      if (k === 0) {
        const sw = document.createElement('span');
        sw.className = 'swatch';
        sw.style.background = SERIES_COLOURS[i % SERIES_COLOURS.length];
        td.append(sw);
      }
      td.append(c);
      tr.append(td);
    });
    return tr;
  });
  $('power-rows').replaceChildren(...rows);
  const cc = crossCheck(total, st.supply_power_w, (st.reasons ?? []).find((r) => /INA226/i.test(r)) ?? null);
  const p = $('ina226');
  p.className = `crosscheck small ${cc.ok === true ? 'ok' : cc.ok === false ? 'warn' : ''}`;
  p.textContent = cc.text;
  p.dataset.ok = String(cc.ok);
}

// ---------------------------------------------------------------------------------------------
// charts

function drawCharts() {
  const ids = history.markerIds();
  const now = state.status?.stamp_s != null && state.statusAt !== null
    ? state.status.stamp_s + statusAgeS()
    : history.lastT;
  const byMarker = (field) => ids.map((id, i) => ({
    label: markerLabel(id).replace('ArUco plate', 'ArUco').replace('Blob ', 'B'),
    colour: SERIES_COLOURS[i % SERIES_COLOURS.length],
    dash: SERIES_DASHES[i % SERIES_DASHES.length],
    points: history.series((s) => s.markers.get(id)?.[field] ?? null),
  }));
  // faces with a legend entry each; sinks thin and dotted in their marker's colour, one legend entry
  const faces = byMarker('face_temp_c').map((s) => ({ ...s, label: `${s.label} face` }));
  const sinks = byMarker('sink_temp_c').map((s) => ({ ...s, label: '', dash: [1, 3], width: 1 }));
  charts.temp.draw([
    ...faces,
    { label: 'background', colour: 'var(--muted)', dash: [2, 2], width: 1.5, points: history.series((s) => s.background_c) },
    { label: 'sinks (thin, dotted)', colour: 'var(--muted)', dash: [1, 3], width: 1, points: [] },
    ...sinks,
  ], now);

  const contrast = byMarker('contrast_k');
  const target = history.series((s) => {
    for (const m of s.markers.values()) if (isNum(m.target_contrast_k)) return m.target_contrast_k;  // signed, see sampleFromStatus
    return null;
  });
  const fallbackTarget = signedTarget(state.status?.markers?.[0]) ?? state.info?.contrast_target_k;
  contrast.push({
    label: 'target', colour: 'var(--text)', dash: [8, 5], width: 1.5, continuous: !target.some(([, v]) => isNum(v)),
    points: target.some(([, v]) => isNum(v)) ? target : (isNum(fallbackTarget) && now ? [[now - 600, fallbackTarget], [now, fallbackTarget]] : []),
  });
  charts.contrast.draw(contrast, now);

  const budget = state.status?.budget_w ?? state.info?.power_budget_w ?? 10;
  charts.power.draw([
    { label: 'markers total', colour: '#7cc4ff', dash: [], width: 2.5, points: history.series((s) => s.total_w) },
    { label: 'INA226 supply', colour: '#ffb640', dash: [6, 3], width: 2, points: history.series((s) => s.supply_w) },
    { label: `budget ${fmt(budget, 0, 'W')}`, colour: '#ff5d5d', dash: [2, 3], width: 1.5, continuous: true, points: now ? [[now - 700, budget], [now + 10, budget]] : [] },
  ], now);
}

// ---------------------------------------------------------------------------------------------
// session

function sessionRows(sess) {
  const rows = [
    ['vehicle', sess.vehicle_id],
    ['intent', sess.intent],
    ['phase', sess.phase ?? 'no hint yet'],
    ['height', isNum(sess.height_m) ? fmt(sess.height_m, 1, 'm') : '–'],
    ['session', sess.session_id],
  ];
  const cv = currentVehicle();
  if (cv) {
    const { v, ageS } = cv;
    const where = isNum(v.x_m) && isNum(v.y_m) ? `x ${fmtSigned(v.x_m, 2, 'm')}, y ${fmtSigned(v.y_m, 2, 'm')}` : 'position unknown';
    const h = isNum(v.height_m) ? `, ${fmt(v.height_m, 2, 'm')} up` : '';
    rows.splice(4, 0, ['vehicle says', `${v.phase}, ${where}${h}${ageS > VEHICLE_FRESH_S ? ` (${fmtDuration(ageS)} ago)` : ''}`]);
  }
  if (isNum(sess.expires_s)) {
    const left = sess.expires_s - (state.status?.stamp_s ?? Date.now() / 1000);
    rows.push(['expires', `${fmtClock(sess.expires_s)} (${left >= 0 ? 'in ' + fmtDuration(left) : 'expired'})`]);
  }
  return rows;
}

function renderSession() {
  const cur = state.status?.session;
  const box = $('session-current');
  if (!cur) {
    const p = document.createElement('p');
    p.className = 'muted';
    p.textContent = 'No vehicle holds the pad.';
    box.replaceChildren(p);
    box.dataset.sessionId = '';
  } else {
    const card = document.createElement('div');
    card.className = 'session-card';
    const head = document.createElement('p');
    head.innerHTML = '<span class="tag warn">◆ held</span> ';
    head.append(`Vehicle ${cur.vehicle_id} holds the pad for ${cur.intent}.`);
    const dl = document.createElement('dl');
    for (const [k, v] of sessionRows(cur)) {
      const dt = document.createElement('dt'); dt.textContent = k;
      const dd = document.createElement('dd'); dd.textContent = v ?? '–';
      dl.append(dt, dd);
    }
    card.append(head, dl);
    box.replaceChildren(card);
    box.dataset.sessionId = cur.session_id;
  }
  const sid = cur?.session_id ?? null;
  if (sid !== state.sessionsFetchedFor) {
    state.sessionsFetchedFor = sid;
    refreshSessions();
  }
}

const RECENT_SESSIONS = 3;

function sessionList(body) {
  if (!body) return [];
  if (Array.isArray(body)) return body;
  return body.recent ?? body.sessions ?? body.history ?? [];
}

async function refreshSessions() {
  let body;
  try { body = await api.get('/api/session'); } catch { return; }
  const v = body?.current?.vehicle;
  if (v && (!state.vehicle || v.received_s > (state.vehicle.received_s ?? 0))) onVehicle(v);
  const list = sessionList(body).slice().sort((a, b) => (b.granted_s ?? b.started_s ?? 0) - (a.granted_s ?? a.started_s ?? 0));
  const tbody = $('session-recent');
  if (!list.length) {
    tbody.innerHTML = '<tr><td colspan="4" class="muted">none</td></tr>';
    return;
  }
  // the newest few: the card stays on the first screen (the event log keeps the rest)
  tbody.replaceChildren(...list.slice(0, RECENT_SESSIONS).map((s) => {
    const tr = document.createElement('tr');
    const ended = s.ended_s ?? s.released_s;
    const why = s.end ?? s.end_reason ?? s.reason ?? '';
    const cells = [
      s.vehicle_id ?? '–',
      s.intent ?? '–',
      isNum(s.granted_s) ? fmtClock(s.granted_s) : '–',
      isNum(ended) ? `${fmtClock(ended)}${why ? ' · ' + why : ''}` : '◆ still holds the pad',
    ];
    for (const c of cells) { const td = document.createElement('td'); td.textContent = c; tr.append(td); }
    return tr;
  }));
}

// ---------------------------------------------------------------------------------------------
// data in

// The Modbus link's counters from /api/health: a noisy line shows as CRC errors and retries.
const LINK_REFRESH_MS = 2000;
const LINK_ROWS = [
  ['polls', 'status polls'], ['missed_polls', 'polls lost to line noise'], ['crc_errors', 'CRC / framing errors'],
  ['timeouts', 'timeouts'], ['retries', 'retries'], ['reconnects', 'reconnects'],
];

async function refreshLink() {
  let body;
  try { body = await api.get('/api/health'); } catch { return; }
  const link = (body && body.link) || {};
  $('link-rows').replaceChildren(...LINK_ROWS.map(([key, label]) => {
    const tr = document.createElement('tr');
    tr.dataset.key = key;
    const th = document.createElement('th');
    th.scope = 'row';
    th.textContent = label;
    const td = document.createElement('td');
    td.textContent = link[key] ?? '–';
    tr.append(th, td);
    return tr;
  }));
}

function eventList(body) {
  if (Array.isArray(body)) return body;
  return body?.events ?? [];
}

async function refreshEvents() {
  try {
    const since = events.lastId;
    events.add(eventList(await api.get('/api/events', { since: since || undefined, limit: 500 })));
  } catch { /* the live feed's banner already tells */ }
}

function telemetryRows(body) {
  if (Array.isArray(body)) return body;
  return body?.rows ?? body?.telemetry ?? body?.samples ?? [];
}

// History from the pad's store: everything after `sinceS` (pad clock), thinned by the service.
async function loadHistory(sinceS) {
  if (!isNum(sinceS)) return;
  try {
    const rows = telemetryRows(await api.get('/api/telemetry', { since: sinceS }));
    for (const r of rows) history.add(normaliseRow(r));
  } catch { /* charts fill from live data */ }
}

function onStatus(st) {
  state.status = st;
  state.statusAt = performance.now();
  history.add(sampleFromStatus(st));
  renderAll();
}

function onEvent(ev) {
  events.add([ev]);
  if (String(ev.kind).startsWith('session')) refreshSessions();
}

function renderAll() {
  renderHeader();
  renderReadiness();
  renderFaultBanner();
  renderConnection();
  renderAge();
  renderTiles();
  renderPower();
  renderSession();
  renderDrawing();
}

function renderDrawing() {
  const cv = currentVehicle();
  const span = renderPad($('pad-svg'), state.info, state.status,
    cv ? { ...cv.v, ageS: cv.ageS, fresh: cv.ageS <= VEHICLE_FRESH_S } : null);
  renderLegend($('pad-legend'), span);
}

// The holder's own state comes faster than the pad's status: it redraws the vehicle and the
// session card's "vehicle says" row at once, not on the next status.
function onVehicle(v) {
  state.vehicle = v;
  state.vehicleAt = performance.now();
  renderSession();
  renderDrawing();
}

async function loadAll() {
  // Captured before any new status arrives: after an outage, fetch the gap since the last sample.
  const lastSampleT = history.lastT;
  try {
    state.info = await api.get('/api/info');
  } catch { /* retried on the next connection */ }
  let padNowS = null;
  try {
    const st = await api.get('/api/status');
    padNowS = st.stamp_s;
    if (!state.status || st.seq !== state.status.seq || st.stamp_s > state.status.stamp_s) onStatus(st);
  } catch { /* idem */ }
  renderAll();
  // The pad's own clock decides what "the last ten minutes" are, not the browser's.
  const sinceS = lastSampleT ?? (isNum(padNowS) ? padNowS - KEEP_S : null);
  await Promise.all([refreshEvents(), loadHistory(sinceS), refreshSessions()]);
  drawCharts();
}

const live = new LiveFeed({
  url: `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/api/live`,
  onStatus,
  onEvent,
  onVehicle,
  onConnection: (up, detail) => {
    const was = state.connected;
    state.connected = up;
    state.disconnect = detail;
    renderConnection();
    renderReadiness();
    if (up && !was) loadAll();
  },
});

renderAll();
live.start();
setInterval(() => {
  if (state.connected && live.lastMessageAt && (performance.now() - live.lastMessageAt) / 1000 > LIVE_SILENCE_S) {
    live.reset(`no data for ${LIVE_SILENCE_S} s`);
  }
  renderAge();
  renderReadiness();
  if (state.vehicle) renderDrawing(); // fades, then drops, a vehicle that went silent
  drawCharts();
}, 1000);
setInterval(refreshSessions, 15000);
refreshLink();
setInterval(refreshLink, LINK_REFRESH_MS);
window.addEventListener('resize', drawCharts);
for (const radio of document.querySelectorAll('input[name="chart-window"]')) {
  radio.addEventListener('change', () => {
    const windowS = Number(radio.value);
    for (const c of Object.values(charts)) c.windowS = windowS;
    $('chart-window-label').textContent = windowS >= 120 ? `${windowS / 60} minutes` : `${windowS} seconds`;
    drawCharts();
  });
}
// for tests and the curious: the page's model
window.tlandDashboard = { state, history, events, operator };

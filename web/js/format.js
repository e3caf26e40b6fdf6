// Pure formatting helpers: numbers with units, plain words for states and faults, colour scales.
// No DOM access here, so the functions can be checked from a browser test with page.evaluate.

export const STATES = {
  READY: { cls: 'ok', icon: '✔', answer: 'Yes — the pad is ready for a landing.' },
  WARMING: { cls: 'warn', icon: '◔', answer: 'Not yet — the markers are warming up.' },
  DEGRADED: { cls: 'warn', icon: '⚠', answer: 'No — the pad is running but something is wrong.' },
  FAULT: { cls: 'bad', icon: '✖', answer: 'No — a firmware fault is latched.' },
  STALE: { cls: 'off', icon: '?', answer: 'Unknown — the pad has no fresh data from its firmware.' },
  OFF: { cls: 'off', icon: '○', answer: 'No — heating is off.' },
};

export function stateInfo(state) {
  return STATES[state] ?? { cls: 'off', icon: '?', answer: `Unknown state ${state}.` };
}

// Firmware fault names (protocol/registers.toml [faults]) in the words an operator uses.
const FAULT_WORDS = {
  face_overtemp: 'marker face too hot',
  sink_overtemp: 'heat sink too hot',
  thermistor_open: 'temperature sensor disconnected (open circuit)',
  thermistor_short: 'temperature sensor short-circuited',
  peltier_open: 'Peltier module not drawing current (open circuit)',
  overcurrent: 'Peltier current above its limit',
  thermal_runaway: 'face temperature not following the drive (thermal runaway)',
  driver_stuck: 'driver stuck on — outputs cut at the main switch',
  fan_fault: 'heat-sink fan stalled',
  watchdog: 'no heartbeat from the pad service — outputs off',
  supply_undervoltage: 'supply voltage too low',
  supply_overvoltage: 'supply voltage too high',
  internal: 'internal firmware error',
};

export function faultWords(code) {
  const key = String(code).trim();
  const base = key.replace(/^ch\d+[.:]/, '').toLowerCase();
  return FAULT_WORDS[base] ?? key.replace(/_/g, ' ');
}

// A reason from the service in plain words: fault codes inside it become the operator's words.
const FAULT_RE = new RegExp(`\\b(${Object.keys(FAULT_WORDS).join('|')})\\b`, 'g');
export function plainReason(reason) {
  return String(reason).replace(FAULT_RE, (code) => FAULT_WORDS[code]);
}

export function isNum(x) {
  return typeof x === 'number' && Number.isFinite(x);
}

export function fmt(x, digits = 1, unit = '') {
  if (!isNum(x)) return '–';
  return `${x.toFixed(digits)}${unit ? ' ' + unit : ''}`;
}

export function fmtSigned(x, digits = 1, unit = '') {
  if (!isNum(x)) return '–';
  return `${x >= 0 ? '+' : '−'}${Math.abs(x).toFixed(digits)}${unit ? ' ' + unit : ''}`;
}

export function fmtDuration(s) {
  if (!isNum(s)) return '–';
  if (s < 0) s = 0;
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  return `${Math.floor(s / 3600)} h ${Math.round((s % 3600) / 60)} min`;
}

export function fmtAge(s) {
  if (!isNum(s)) return 'no update yet';
  if (s < 1) return 'updated just now';
  return `updated ${fmtDuration(s)} ago`;
}

export function fmtClock(stampS) {
  if (!isNum(stampS)) return '–';
  const d = new Date(stampS * 1000);
  const pad = (n) => String(n).padStart(2, '0');
  return `${pad(d.getHours())}:${pad(d.getMinutes())}:${pad(d.getSeconds())}`;
}

export function fmtDateTime(stampS) {
  if (!isNum(stampS)) return '–';
  const d = new Date(stampS * 1000);
  const today = new Date();
  const sameDay = d.toDateString() === today.toDateString();
  return sameDay ? fmtClock(stampS) : `${d.toISOString().slice(0, 10)} ${fmtClock(stampS)}`;
}

export function fmtLatLon(lat, lon) {
  if (!isNum(lat) || !isNum(lon)) return '–';
  return `${Math.abs(lat).toFixed(5)}° ${lat >= 0 ? 'N' : 'S'}, ${Math.abs(lon).toFixed(5)}° ${lon >= 0 ? 'E' : 'W'}`;
}

export function markerName(marker) {
  if (!marker) return 'marker';
  return marker.kind === 'aruco' ? `ArUco plate ${marker.marker_id}` : `Blob ${marker.marker_id}`;
}

// Thermal colour map ("ironbow"-like: black, purple, red, orange, yellow, white) for t in [0, 1].
const IRON = [
  [0.0, [10, 10, 30]], [0.2, [80, 20, 120]], [0.4, [180, 30, 90]],
  [0.6, [235, 90, 20]], [0.8, [250, 190, 30]], [1.0, [255, 250, 220]],
];

export function ironbow(t) {
  if (!isNum(t)) return 'rgb(90,90,90)';
  t = Math.min(1, Math.max(0, t));
  for (let i = 1; i < IRON.length; i++) {
    const [t1, c1] = IRON[i];
    const [t0, c0] = IRON[i - 1];
    if (t <= t1) {
      const f = (t - t0) / (t1 - t0);
      const c = c0.map((v, k) => Math.round(v + (c1[k] - v) * f));
      return `rgb(${c[0]},${c[1]},${c[2]})`;
    }
  }
  return 'rgb(255,250,220)';
}

// The temperature span the pad drawing maps onto the colour ramp, like a thermal camera's
// auto-range: from a little below the background (further down when a marker is cold) to the
// background plus 1.5 times the largest target contrast. A marker at its target glows orange.
export function thermalSpan(backgroundC, targetK, anyCold = false) {
  const bg = isNum(backgroundC) ? backgroundC : 15;
  const k = isNum(targetK) && targetK > 0 ? Math.abs(targetK) : 8;
  return { lo: bg - (anyCold ? 1.5 : 0.25) * k, hi: bg + 1.5 * k };
}

export function thermalColour(tempC, span) {
  if (!isNum(tempC)) return 'rgb(90,90,90)';
  return ironbow((tempC - span.lo) / (span.hi - span.lo));
}

// The service reports contrast_k signed (face minus background) and target_contrast_k as a
// magnitude; a cold marker's target is below the background, so give the target its sign.
export function signedTarget(ms) {
  if (!ms || !isNum(ms.target_contrast_k)) return null;
  return (ms.polarity === 'cold' ? -1 : 1) * Math.abs(ms.target_contrast_k);
}

// How far a marker is towards its target, 0..1 (contrast the wrong way counts as 0).
export function contrastFraction(ms) {
  const t = signedTarget(ms);
  if (!isNum(t) || t === 0 || !isNum(ms.contrast_k)) return 0;
  return Math.max(0, Math.min(1, ms.contrast_k / t));
}

// How a marker stands against its target: 'ok' at contrast, 'warn' short of it, 'bad' faulted,
// 'off' disabled. Always paired with a word (see contrastWord).
export function markerClass(ms) {
  if (!ms) return 'off';
  if (ms.faults && ms.faults.length) return 'bad';
  if (!ms.enabled) return 'off';
  return ms.at_contrast ? 'ok' : 'warn';
}

export function contrastWord(ms) {
  switch (markerClass(ms)) {
    case 'ok': return '✔ at contrast';
    case 'warn': return '◔ short of target';
    case 'bad': return '✖ fault';
    default: return '○ off';
  }
}

// INA226 cross-check: the supply's own measurement against the sum the firmware reports.
// The supply also feeds the electronics, so it reads a little higher; a difference beyond
// the tolerance means a sensor or a channel estimate is wrong.
export const CROSSCHECK_TOLERANCE_W = 1.0;
export const CROSSCHECK_TOLERANCE_FRAC = 0.15;

// The pad's own verdict (a DEGRADED reason naming the INA226, from pad_service/readiness.py,
// which also knows the electronics' share of the supply) overrides the page's estimate.
export function crossCheck(totalW, supplyW, padVerdict = null) {
  if (padVerdict) return { ok: false, diffW: isNum(supplyW) && isNum(totalW) ? supplyW - totalW : null, text: `⚠ The pad reports: ${padVerdict}.` };
  if (!isNum(supplyW)) return { ok: null, diffW: null, text: 'INA226 supply reading not available.' };
  if (!isNum(totalW)) return { ok: null, diffW: null, text: `INA226 reads ${fmt(supplyW, 2, 'W')}.` };
  const diffW = supplyW - totalW;
  const tol = Math.max(CROSSCHECK_TOLERANCE_W, CROSSCHECK_TOLERANCE_FRAC * Math.max(totalW, supplyW));
  const ok = Math.abs(diffW) <= tol;
  const text = ok
    ? `✔ INA226 supply reads ${fmt(supplyW, 2, 'W')} (${fmtSigned(diffW, 2, 'W')} vs markers): agrees.`
    : `⚠ INA226 supply reads ${fmt(supplyW, 2, 'W')}, markers report ${fmt(totalW, 2, 'W')}: ` +
      `they disagree by ${fmt(Math.abs(diffW), 2, 'W')} (tolerance ${fmt(tol, 2, 'W')}).`;
  return { ok, diffW, text };
}

// A fixed palette for per-marker series; every series also gets its own dash pattern and the
// legend names it, so the charts do not rely on colour alone.
export const SERIES_COLOURS = ['#7cc4ff', '#ffb640', '#3ecf6e', '#ff7ab6', '#c9a2ff', '#f0e442', '#56e0d0', '#ff8a5c'];
export const SERIES_DASHES = [[], [6, 3], [2, 3], [8, 3, 2, 3], [1, 2], [10, 4], [4, 4], [3, 6]];

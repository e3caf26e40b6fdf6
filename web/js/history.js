// The last ten minutes of samples, from /api/telemetry when the page opens and from every live
// status after that. Each sample: {t, total_w, supply_w, background_c, markers: Map(id -> {...})}.

import { isNum, signedTarget } from './format.js';

export const KEEP_S = 660;
const FIELDS = ['face_temp_c', 'sink_temp_c', 'contrast_k', 'target_contrast_k', 'duty_permille', 'power_w'];
// pad_service's telemetry rows use the short names (pad_service/api.py docstring)
const ALIASES = { face_c: 'face_temp_c', sink_c: 'sink_temp_c', background_c: 'background_temp_c' };
const canon = (f) => ALIASES[f] ?? f;

function num(x) {
  const v = typeof x === 'string' ? Number(x) : x;
  return isNum(v) ? v : null;
}

// A telemetry row in any of the shapes a service may reasonably produce: markers as a list of
// objects with marker_id, as an object keyed by id, or flattened keys such as "m0_face_temp_c",
// "ch0.face_temp_c" or "face_temp_c_0".
export function normaliseRow(row) {
  if (!row || typeof row !== 'object') return null;
  const t = num(row.stamp_s ?? row.t ?? row.time_s);
  if (t === null) return null;
  const markers = new Map();
  const put = (id, field, value) => {
    const key = Number(id);
    if (!Number.isInteger(key)) return;
    if (!markers.has(key)) markers.set(key, {});
    markers.get(key)[field] = num(value);
  };
  const ms = row.markers ?? row.channels;
  if (Array.isArray(ms)) {
    ms.forEach((m, i) => {
      for (const [f, v] of Object.entries(m ?? {})) if (FIELDS.includes(canon(f))) put(m.marker_id ?? m.channel ?? i, canon(f), v);
    });
  } else if (ms && typeof ms === 'object') {
    for (const [id, m] of Object.entries(ms)) for (const [f, v] of Object.entries(m ?? {})) if (FIELDS.includes(canon(f))) put(id, canon(f), v);
  }
  for (const [k, v] of Object.entries(row)) {
    let m = /^(?:m|ch|marker)_?(\d+)[._](\w+)$/.exec(k);
    if (m && FIELDS.includes(canon(m[2]))) { put(m[1], canon(m[2]), v); continue; }
    m = /^(\w+?)[._](\d+)$/.exec(k);
    if (m && FIELDS.includes(canon(m[1]))) put(m[2], canon(m[1]), v);
  }
  return {
    t,
    total_w: num(row.total_power_w),
    supply_w: num(row.supply_power_w),
    background_c: num(row.background_temp_c ?? row.background_c),
    markers,
  };
}

export function sampleFromStatus(status) {
  return normaliseRow({
    stamp_s: status.stamp_s,
    total_power_w: status.total_power_w,
    supply_power_w: status.supply_power_w,
    background_temp_c: status.background_temp_c,
    // targets with their sign, so a cold marker's target line sits below zero like its contrast
    markers: (status.markers ?? []).map((m) => ({ ...m, target_contrast_k: signedTarget(m) })),
  });
}

export class History {
  constructor() {
    this.samples = [];
  }

  get lastT() {
    return this.samples.length ? this.samples[this.samples.length - 1].t : null;
  }

  add(sample) {
    if (!sample) return;
    const n = this.samples.length;
    if (n && sample.t <= this.samples[n - 1].t) {
      if (sample.t === this.samples[n - 1].t) return;
      // out of order (history arriving after live data): insert in place
      let i = n - 1;
      while (i > 0 && this.samples[i - 1].t > sample.t) i--;
      if (this.samples[i - 1]?.t === sample.t) return;
      this.samples.splice(i, 0, sample);
    } else {
      this.samples.push(sample);
    }
    const cut = this.samples[this.samples.length - 1].t - KEEP_S;
    let drop = 0;
    while (drop < this.samples.length && this.samples[drop].t < cut) drop++;
    if (drop) this.samples.splice(0, drop);
  }

  series(pick) {
    const pts = [];
    for (const s of this.samples) pts.push([s.t, pick(s)]);
    return pts;
  }

  markerIds() {
    const ids = new Set();
    for (const s of this.samples) for (const id of s.markers.keys()) ids.add(id);
    return [...ids].sort((a, b) => a - b);
  }
}

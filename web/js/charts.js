// Time-series charts on a canvas: the last WINDOW_S seconds, auto-scaled y with round ticks,
// one colour AND one dash pattern per series, and a legend that names every line.

import { isNum } from './format.js';

export const WINDOW_S = 600;
// samples further apart than this are not joined, so an outage shows as a gap (the service
// stores telemetry every few seconds; live statuses come at >= 2 Hz)
export const GAP_S = 12;

function cssVar(name, fallback) {
  const v = getComputedStyle(document.documentElement).getPropertyValue(name).trim();
  return v || fallback;
}

// a series colour may name a theme variable, "var(--text)", so it follows the colour scheme
function resolve(colour) {
  const m = /^var\((--[\w-]+)\)$/.exec(colour ?? '');
  return m ? cssVar(m[1], '#888') : colour;
}

export function niceTicks(lo, hi, maxTicks = 5) {
  if (!isNum(lo) || !isNum(hi)) return [];
  if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
  const raw = (hi - lo) / maxTicks;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((f) => f * mag).find((s) => s >= raw) ?? 10 * mag;
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-6; v += step) ticks.push(+v.toFixed(10));
  return ticks;
}

export class TimeChart {
  constructor(canvas, { windowS = WINDOW_S, unit = '', minSpan = 1, includeZero = false } = {}) {
    this.canvas = canvas;
    this.windowS = windowS;
    this.unit = unit;
    this.minSpan = minSpan;
    this.includeZero = includeZero;
  }

  draw(series, nowS) {
    const c = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(200, c.clientWidth), h = Math.max(120, c.clientHeight);
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr);
      c.height = Math.round(h * dpr);
    }
    const ctx = c.getContext('2d');
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const text = cssVar('--text', '#e8edf2'), muted = cssVar('--muted', '#a9b4c0'), line = cssVar('--line', '#3a4552');
    ctx.font = '12px system-ui, sans-serif';

    // legend rows at the top
    let lx = 8, ly = 14;
    for (const s of series) {
      const label = s.label;
      if (!label) continue;
      const wLabel = ctx.measureText(label).width + 34;
      if (lx + wLabel > w - 4) { lx = 8; ly += 16; }
      ctx.strokeStyle = resolve(s.colour); ctx.lineWidth = s.width ?? 2; ctx.setLineDash(s.dash ?? []);
      ctx.beginPath(); ctx.moveTo(lx, ly - 4); ctx.lineTo(lx + 24, ly - 4); ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = text; ctx.fillText(label, lx + 28, ly);
      lx += wLabel;
    }
    const top = ly + 10, left = 44, right = w - 8, bottom = h - 20;
    if (!isNum(nowS)) {
      ctx.fillStyle = muted; ctx.fillText('waiting for data…', left + 10, (top + bottom) / 2);
      return;
    }
    const t0 = nowS - this.windowS;

    let lo = Infinity, hi = -Infinity;
    for (const s of series) for (const [t, v] of s.points) if (t >= t0 && isNum(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (!isNum(lo)) { lo = 0; hi = this.minSpan; }
    if (this.includeZero) lo = Math.min(lo, 0);
    if (hi - lo < this.minSpan) { const mid = (hi + lo) / 2; lo = mid - this.minSpan / 2; hi = mid + this.minSpan / 2; if (this.includeZero && lo < 0 && mid >= 0) { hi -= lo; lo = 0; } }
    const pad = (hi - lo) * 0.06; lo -= this.includeZero && lo === 0 ? 0 : pad; hi += pad;
    const X = (t) => left + ((t - t0) / this.windowS) * (right - left);
    const Y = (v) => bottom - ((v - lo) / (hi - lo)) * (bottom - top);

    // grid and axes
    ctx.strokeStyle = line; ctx.lineWidth = 1; ctx.fillStyle = muted;
    for (const v of niceTicks(lo, hi, Math.max(2, Math.floor((bottom - top) / 32)))) {
      const y = Y(v);
      ctx.beginPath(); ctx.moveTo(left, y); ctx.lineTo(right, y); ctx.stroke();
      ctx.textAlign = 'right'; ctx.fillText(String(v), left - 4, y + 4);
    }
    ctx.textAlign = 'center';
    const stepS = this.windowS <= 120 ? 15 : this.windowS <= 300 ? 60 : 120;
    // label every grid line if there is room, else every second or third (narrow phone charts)
    const pxPerStep = ((right - left) * stepS) / this.windowS;
    const every = pxPerStep >= 60 ? 1 : pxPerStep >= 30 ? 2 : 3;
    for (let i = 0, ago = 0; ago <= this.windowS + 1e-6; i++, ago += stepS) {
      const x = X(nowS - ago);
      ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, bottom); ctx.stroke();
      if (i % every) continue;
      const label = ago === 0 ? 'now' : ago < 60 || ago % 60 ? `−${ago} s` : `−${ago / 60} min`;
      const half = ctx.measureText(label).width / 2;
      ctx.fillText(label, Math.min(Math.max(x, half + 2), w - half - 2), h - 5);
    }
    ctx.textAlign = 'left';

    // lines (a gap in the data longer than GAP_S breaks the line, so an outage is visible)
    ctx.save();
    ctx.beginPath(); ctx.rect(left, top, right - left, bottom - top); ctx.clip();
    for (const s of series) {
      ctx.strokeStyle = resolve(s.colour); ctx.lineWidth = s.width ?? 2; ctx.setLineDash(s.dash ?? []);
      ctx.beginPath();
      let prevT = null;
      for (const [t, v] of s.points) {
        if (!isNum(v) || (t < t0 - GAP_S && !s.continuous)) { prevT = null; continue; }
        if (prevT === null || (!s.continuous && t - prevT > GAP_S)) ctx.moveTo(X(t), Y(v)); else ctx.lineTo(X(t), Y(v));
        prevT = t;
      }
      ctx.stroke();
    }
    ctx.restore();
    ctx.setLineDash([]);
  }
}

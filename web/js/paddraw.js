// Top-down drawing of the pad to scale, in SVG user units of metres.
//
// Pad frame P (DESIGN.md): x along the reference edge ("pad north", drawn up), y to its right
// (drawn right), origin at the landing point. Each marker face is drawn at its true size
// (margin included), filled with its face temperature on a thermal ramp, outlined by how it
// stands against its target contrast, and labelled with a symbol and the number. The vehicle
// holding the session is drawn where its own state says it is (x_m, y_m in P), with its height;
// off the drawing it sits at the edge, pointing the way, with its distance.

import { contrastWord, fmt, fmtSigned, isNum, markerClass, markerName, signedTarget, thermalColour, thermalSpan, ironbow } from './format.js';

const NS = 'http://www.w3.org/2000/svg';
const OUTLINE = { ok: '#3ecf6e', warn: '#ffb640', bad: '#ff5d5d', off: '#9aa7b4' };
const DASH = { ok: '', warn: '0.02 0.012', bad: '', off: '0.008 0.008' };

function el(name, attrs = {}, text) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (text !== undefined) e.textContent = text;
  return e;
}

export function padGeometry(info) {
  const sx = info.size_x_m, sy = info.size_y_m;
  const margin = 0.16 * Math.max(sx, sy);
  const width = sy + 2 * margin, height = sx + 2 * margin;
  // P (x north, y right) -> SVG (u right, v down)
  const toSvg = (x, y) => [margin + sy / 2 + y, margin + sx / 2 - x];
  return { sx, sy, margin, width, height, toSvg, font: 0.046 * Math.max(sx, sy) };
}

const VEHICLE_COLOUR = '#56e0d0';
export const VEHICLE_RADIUS_M = 0.17; // drawn footprint of a small quadcopter

// The vehicle's mark: a ring (dashed when its estimate is not healthy), a dot at its position, a
// tick along its yaw (psi from pad north towards y), and "uav-01 0.90 m". `vehicle` carries the
// VehicleState fields plus ageS and fresh (from app.js).
function drawVehicle(svg, g, vehicle) {
  const grp = el('g', { id: 'pad-vehicle', class: 'pad-vehicle', 'data-vehicle-id': vehicle.vehicle_id,
    'data-fresh': String(!!vehicle.fresh), opacity: vehicle.fresh ? 1 : 0.5 });
  const h = isNum(vehicle.height_m) ? vehicle.height_m : (isNum(vehicle.z_m) ? -vehicle.z_m : null);
  const hText = isNum(h) ? fmt(h, h < 10 ? 2 : 1, 'm') : 'height unknown';
  const age = vehicle.fresh ? '' : ` · ${Math.round(vehicle.ageS)} s ago`;
  grp.dataset.heightM = isNum(h) ? String(h) : '';
  if (!isNum(vehicle.x_m) || !isNum(vehicle.y_m)) {
    grp.dataset.onDrawing = 'false';
    grp.append(el('text', { x: g.width / 2, y: g.height - g.font * 0.5, 'font-size': g.font, 'text-anchor': 'middle', fill: VEHICLE_COLOUR },
      `✈ ${vehicle.vehicle_id} ${hText}, position unknown${age}`));
    svg.append(grp);
    return `Vehicle ${vehicle.vehicle_id} ${hText} above the pad, position unknown`;
  }
  const [pu, pv] = g.toSvg(vehicle.x_m, vehicle.y_m);
  const inset = g.font * 0.8;
  const cu = Math.min(g.width - inset, Math.max(inset, pu));
  const cv = Math.min(g.height - inset, Math.max(inset, pv));
  const on = cu === pu && cv === pv;
  grp.dataset.onDrawing = String(on);
  grp.dataset.xM = String(vehicle.x_m);
  grp.dataset.yM = String(vehicle.y_m);
  const sw = g.font * 0.12;
  if (on) {
    grp.append(el('circle', { class: 'vehicle-ring', cx: pu, cy: pv, r: VEHICLE_RADIUS_M, fill: VEHICLE_COLOUR, 'fill-opacity': 0.12,
      stroke: VEHICLE_COLOUR, 'stroke-width': sw, 'stroke-dasharray': vehicle.estimate_healthy ? '' : `${sw * 2} ${sw * 1.5}` }));
    grp.append(el('circle', { class: 'vehicle-dot', cx: pu, cy: pv, r: g.font * 0.22, fill: VEHICLE_COLOUR }));
    if (isNum(vehicle.yaw_rad)) {
      const [hu, hv] = g.toSvg(vehicle.x_m + VEHICLE_RADIUS_M * Math.cos(vehicle.yaw_rad), vehicle.y_m + VEHICLE_RADIUS_M * Math.sin(vehicle.yaw_rad));
      grp.append(el('line', { x1: pu, y1: pv, x2: hu, y2: hv, stroke: VEHICLE_COLOUR, 'stroke-width': sw * 1.4 }));
    }
  } else {
    // an arrow at the edge, pointing towards where the vehicle is
    const a = Math.atan2(pv - cv, pu - cu);
    const l = g.font * 0.9;
    const tip = [cu + l * Math.cos(a) * 0.5, cv + l * Math.sin(a) * 0.5];
    const b1 = [cu + l * Math.cos(a + 2.5) * 0.5, cv + l * Math.sin(a + 2.5) * 0.5];
    const b2 = [cu + l * Math.cos(a - 2.5) * 0.5, cv + l * Math.sin(a - 2.5) * 0.5];
    grp.append(el('path', { class: 'vehicle-arrow', d: `M${tip[0]},${tip[1]} L${b1[0]},${b1[1]} L${b2[0]},${b2[1]} Z`, fill: VEHICLE_COLOUR }));
  }
  const dist = Math.hypot(vehicle.x_m, vehicle.y_m);
  const where = on ? '' : ` · ${fmt(dist, 1, 'm')} away`;
  // above the ring (below it near the top edge), clear of the marker labels beside the markers
  const reach = on ? VEHICLE_RADIUS_M : g.font * 0.6;
  const below = cv - reach - g.font * 1.2 < 0;
  const anchor = cu < g.width * 0.3 ? 'start' : cu > g.width * 0.7 ? 'end' : 'middle';
  grp.append(el('text', { x: cu, y: below ? cv + reach + g.font * 1.1 : cv - reach - g.font * 0.3, 'font-size': g.font,
    'font-weight': 700, 'text-anchor': anchor, fill: VEHICLE_COLOUR, class: 'vehicle-label' },
  `✈ ${vehicle.vehicle_id} ${hText}${where}${age}`));
  svg.append(grp);
  return `Vehicle ${vehicle.vehicle_id} at x ${fmtSigned(vehicle.x_m, 2, 'm')}, y ${fmtSigned(vehicle.y_m, 2, 'm')}, ${hText} above the pad${on ? '' : ' (off the drawing)'}`;
}

export function renderPad(svg, info, status, vehicle = null) {
  if (!info) return;
  const g = padGeometry(info);
  svg.setAttribute('viewBox', `0 0 ${g.width.toFixed(3)} ${g.height.toFixed(3)}`);
  const title = svg.querySelector('title');
  svg.replaceChildren();
  if (title) svg.append(title);
  const byId = new Map((status?.markers ?? []).map((m) => [m.marker_id, m]));
  const targetK = Math.max(...(status?.markers ?? []).map((m) => Math.abs(m.target_contrast_k ?? 0)), info.contrast_target_k ?? 8);
  const anyCold = status?.markers?.length ? status.markers.some((m) => m.polarity === 'cold') : info.markers.some((m) => m.polarity === 'cold');
  const span = thermalSpan(status?.background_temp_c, targetK, anyCold);

  // the pad plate, drawn at the colour of the background temperature
  const [u0, v0] = g.toSvg(g.sx / 2, -g.sy / 2);
  svg.append(el('rect', {
    x: u0, y: v0, width: g.sy, height: g.sx, stroke: '#8895a3',
    fill: isNum(status?.background_temp_c) ? thermalColour(status.background_temp_c, span) : '#2a2f36',
    'stroke-width': g.font * 0.12,
  }));

  // landing point
  const [cu, cv] = g.toSvg(0, 0);
  const r = g.font * 0.9;
  svg.append(el('path', { d: `M${cu - r},${cv} H${cu + r} M${cu},${cv - r} V${cv + r}`, stroke: '#e8edf2', 'stroke-width': g.font * 0.08 }));
  svg.append(el('circle', { cx: cu, cy: cv, r: r * 0.6, fill: 'none', stroke: '#e8edf2', 'stroke-width': g.font * 0.06 }));

  // axes, in the margins: x = pad north (up), y = right
  const [tu, tv] = g.toSvg(g.sx / 2, 0);
  svg.append(el('text', { x: tu, y: tv - g.font * 0.6, 'font-size': g.font * 0.85, 'text-anchor': 'middle', class: 'sub' }, '↑ x, pad north'));
  const [ru, rv] = g.toSvg(0, g.sy / 2);
  svg.append(el('text', { x: ru + g.font * 0.4, y: rv + g.font * 0.3, 'font-size': g.font * 0.85, class: 'sub' }, 'y →'));

  // true north, from the site's heading (pad x is heading_deg clockwise from true north)
  const heading = info.site?.heading_deg ?? 0;
  const [nu, nv] = [g.width - g.margin * 0.5, g.margin * 0.5];
  const na = (-heading * Math.PI) / 180;
  const nl = g.margin * 0.32;
  const tip = [nu + nl * Math.sin(na), nv - nl * Math.cos(na)];
  const tail = [nu - nl * Math.sin(na), nv + nl * Math.cos(na)];
  svg.append(el('line', { x1: tail[0], y1: tail[1], x2: tip[0], y2: tip[1], stroke: '#a9b4c0', 'stroke-width': g.font * 0.1 }));
  svg.append(el('circle', { cx: tip[0], cy: tip[1], r: g.font * 0.15, fill: '#a9b4c0' }));
  svg.append(el('text', { x: nu - g.margin * 0.1, y: nv + nl + g.font * 1.1, 'font-size': g.font * 0.8, 'text-anchor': 'middle' }, `N ${Math.round(heading)}°`));

  // scale bar
  const bar = g.sx >= 2 ? 0.5 : 0.25;
  const [bu, bv] = [g.width - g.margin * 0.3 - bar, g.height - g.margin * 0.35];
  svg.append(el('path', { d: `M${bu},${bv - g.font * 0.3} V${bv} H${bu + bar} V${bv - g.font * 0.3}`, stroke: '#a9b4c0', fill: 'none', 'stroke-width': g.font * 0.08 }));
  svg.append(el('text', { x: bu + bar / 2, y: bv - g.font * 0.5, 'font-size': g.font * 0.8, 'text-anchor': 'middle' }, `${Math.round(bar * 100)} cm`));

  // markers
  const described = [];
  for (const m of info.markers) {
    const ms = byId.get(m.marker_id);
    const cls = markerClass(ms);
    const outer = m.size_m + 2 * (m.margin_m ?? 0);
    const [mu, mv] = g.toSvg(m.x_m, m.y_m);
    const grp = el('g', { 'data-marker-id': m.marker_id, 'data-class': cls, class: `pad-marker ${cls}` });
    grp.append(el('title', {}, `${markerName(m)}: ${contrastWord(ms)}`));
    grp.append(el('rect', {
      x: mu - outer / 2, y: mv - outer / 2, width: outer, height: outer,
      fill: thermalColour(ms?.face_temp_c, span),
      stroke: OUTLINE[cls], 'stroke-width': Math.max(outer * 0.08, g.font * 0.14), 'stroke-dasharray': DASH[cls],
    }));
    if (m.kind === 'aruco') {
      // the printed pattern's outline inside the heated margin
      grp.append(el('rect', {
        x: mu - m.size_m / 2, y: mv - m.size_m / 2, width: m.size_m, height: m.size_m,
        fill: 'none', stroke: '#000', 'stroke-opacity': 0.55, 'stroke-width': m.size_m * 0.06,
      }));
    }
    // label towards the pad's centre so it stays on the drawing
    const right = m.y_m <= 0;
    const lu = mu + (right ? 1 : -1) * (outer / 2 + g.font * 0.35);
    const symbol = { ok: '✔', warn: '◔', bad: '✖', off: '○' }[cls];
    const contrast = ms ? fmtSigned(ms.contrast_k, 1, 'K') : '–';
    const label = `${symbol} ${m.kind === 'aruco' ? 'A' : 'B'}${m.marker_id} ${contrast}`;
    const txt = el('text', { x: lu, y: mv - g.font * 0.1, 'font-size': g.font, 'text-anchor': right ? 'start' : 'end', 'font-weight': 700 }, label);
    const sub = el('text', { x: lu, y: mv + g.font * 0.95, 'font-size': g.font * 0.8, 'text-anchor': right ? 'start' : 'end', class: 'sub' },
      ms ? `${fmt(ms.face_temp_c, 1, '°C')} / ${fmtSigned(signedTarget(ms), 0, 'K')}` : 'no data');
    grp.append(txt, sub);
    svg.append(grp);
    described.push(`${markerName(m)} ${contrastWord(ms)} ${contrast}`);
  }
  if (vehicle) described.push(drawVehicle(svg, g, vehicle));
  if (title) title.textContent = `Pad ${info.pad_id}, ${g.sx} by ${g.sy} m, seen from above. ` + described.join('; ');
  return span;
}

export function renderLegend(div, span) {
  if (!span) return;
  const stops = Array.from({ length: 11 }, (_, i) => `${ironbow(i / 10)} ${i * 10}%`).join(', ');
  div.innerHTML = '';
  const ramp = document.createElement('span');
  ramp.className = 'legend-ramp';
  ramp.style.background = `linear-gradient(90deg, ${stops})`;
  const lo = document.createElement('span');
  lo.className = 'num';
  lo.textContent = fmt(span.lo, 0, '°C');
  const hi = document.createElement('span');
  hi.className = 'num';
  hi.textContent = fmt(span.hi, 0, '°C');
  const ramps = document.createElement('span');
  ramps.append(lo, ' ', ramp, ' ', hi);
  ramps.style.display = 'inline-flex';
  ramps.style.alignItems = 'center';
  ramps.style.gap = '4px';
  const key = document.createElement('span');
  key.textContent = 'fill = face temperature · ✔ solid = at contrast · ◔ dashed = short of target · ✖ = fault · ○ = off';
  div.append(ramps, key);
}

// tland fleet page: polls the registry's /api/fleet and draws the table. No framework, no build.
"use strict";

const POLL_MS = 2000;
// Tag tone and a symbol per state, so colour is never the only signal (web/common.css).
const TONES = {
  READY: ["ok", "✓"], WARMING: ["warn", "…"], DEGRADED: ["warn", "!"], FAULT: ["bad", "✗"],
  OFF: ["off", "○"], STALE: ["off", "?"], UNKNOWN: ["off", "?"], OFFLINE: ["bad", "✗"],
};
const $ = (id) => document.getElementById(id);
let selected = null;  // pad id whose history is shown

function params() {
  const p = new URLSearchParams();
  const lat = $("lat").value.trim(), lon = $("lon").value.trim(), radius = $("radius").value.trim();
  if (lat !== "" || lon !== "") p.set("near", `${lat},${lon}`);
  if (radius !== "") p.set("radius_m", String(parseFloat(radius) * 1000));
  if ($("ready").checked) p.set("ready", "true");
  if ($("online").checked) p.set("online", "true");
  p.set("limit", "1000");
  return p;
}

function ago(nowS, thenS) {
  const d = Math.max(0, nowS - thenS);
  if (d < 60) return `${d.toFixed(0)} s ago`;
  if (d < 3600) return `${(d / 60).toFixed(0)} min ago`;
  if (d < 86400) return `${(d / 3600).toFixed(1)} h ago`;
  return `${(d / 86400).toFixed(1)} d ago`;
}

function km(m) {
  if (m === null || m === undefined) return "";
  return m < 1000 ? `${m.toFixed(0)} m` : `${(m / 1000).toFixed(2)} km`;
}

// Each cell carries its column's name: on a phone a row is a card of "name: value" lines
// (fleet.css), where a ten-column table would be cut at the screen's edge.
function columnNames() {
  return [...document.querySelectorAll("#pads thead th")].map((th) => th.textContent.trim());
}

function cell(tr, text, cls) {
  const td = document.createElement("td");
  td.textContent = text;
  if (cls) td.className = cls;
  tr.appendChild(td);
  return td;
}

function label(tr) {
  const names = columnNames();
  [...tr.children].forEach((td, i) => { if (names[i]) td.dataset.label = names[i]; });
}

function plural(n, word) {
  return `${n} ${word}${n === 1 ? "" : "s"}`;
}

function draw(data) {
  const rows = $("rows");
  rows.replaceChildren();
  if (data.pads.length === 0) {
    const tr = document.createElement("tr");
    cell(tr, "no pads match", "muted").colSpan = 10;
    rows.appendChild(tr);
  }
  let online = 0, ready = 0;
  for (const p of data.pads) {
    const rec = p.record, st = rec.last_status, info = rec.info;
    if (rec.online) online++;
    if (p.ready) ready++;
    const tr = document.createElement("tr");
    tr.dataset.padId = rec.pad_id;
    if (!rec.online) tr.className = "offline";
    cell(tr, rec.pad_id);
    cell(tr, info.name);
    const state = !rec.online ? "OFFLINE" : (st ? st.state : "UNKNOWN");
    const badge = document.createElement("span");
    const [tone, mark] = TONES[state] || ["off", "·"];
    const stale = state === "READY" && !p.ready;
    badge.className = `tag ${stale ? "warn" : tone} state`;
    badge.dataset.state = state;
    badge.textContent = `${stale ? "!" : mark} ${stale ? "READY (stale)" : state}`;
    badge.title = st && st.reasons.length ? st.reasons.join("; ") : "";
    const tdState = document.createElement("td");
    tdState.appendChild(badge);
    tr.appendChild(tdState);
    cell(tr, rec.online ? "yes" : "no");
    cell(tr, km(rec.distance_m), "num");
    cell(tr, `${info.site.lat_deg.toFixed(5)}, ${info.site.lon_deg.toFixed(5)}`, "num");
    cell(tr, st ? `${st.total_power_w.toFixed(1)} / ${st.budget_w.toFixed(0)} W` : "", "num");
    cell(tr, ago(data.now_s, rec.last_seen_s));
    cell(tr, st && st.session ? `${st.session.vehicle_id} (${st.session.intent})` : "");
    const tdLink = document.createElement("td");
    if (p.dashboard_url) {
      const a = document.createElement("a");
      a.href = p.dashboard_url;
      a.textContent = "open";
      a.target = "_blank";
      a.rel = "noopener";
      tdLink.appendChild(a);
    }
    tr.appendChild(tdLink);
    label(tr);
    tr.addEventListener("click", (ev) => { if (ev.target.tagName !== "A") showDetail(rec.pad_id); });
    rows.appendChild(tr);
  }
  $("summary").textContent = `${plural(data.pads.length, "pad")} · ${online} online · ${ready} ready`;
}

function setConn(ok) {
  $("conn").className = `tag ${ok ? "ok" : "bad"}`;
  $("conn").textContent = ok ? "registry: connected" : "registry: unreachable";
}

async function refresh() {
  try {
    const res = await fetch(`api/fleet?${params()}`);
    const body = await res.json();
    if (!res.ok) {
      $("error").hidden = false;
      $("error").textContent = `${body.error}: ${(body.details || []).join("; ")}`;
      setConn(true);
      return;
    }
    $("error").hidden = true;
    setConn(true);
    draw(body);
    if (selected) showDetail(selected);
  } catch (err) {
    setConn(false);
    $("summary").textContent = `registry unreachable (${err})`;
  }
}

async function showDetail(padId) {
  selected = padId;
  const res = await fetch(`api/pads/${encodeURIComponent(padId)}?limit=20`);
  if (!res.ok) return;
  const body = await res.json();
  const st = body.record.last_status;
  $("detail").hidden = false;
  $("detail-title").textContent = `${padId}: ${body.record.info.name}`;
  $("detail-reasons").textContent = st && st.reasons.length ? `not ready: ${st.reasons.join("; ")}` : "";
  const tb = $("history");
  tb.replaceChildren();
  for (const s of body.history.slice().reverse()) {
    const tr = document.createElement("tr");
    cell(tr, new Date(s.stamp_s * 1000).toISOString().replace("T", " ").slice(0, 19));
    cell(tr, s.state);
    cell(tr, s.ready ? "yes" : "no");
    cell(tr, s.online ? "yes" : "no");
    tb.appendChild(tr);
  }
}

$("filters").addEventListener("submit", (ev) => { ev.preventDefault(); refresh(); });
$("clear").addEventListener("click", () => { $("filters").reset(); refresh(); });
refresh();
setInterval(refresh, POLL_MS);

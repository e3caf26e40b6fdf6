// The pad service's HTTP API (pad_service/api.py) and its live WebSocket, seen from the page.

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

async function readBody(resp) {
  const text = await resp.text();
  try { return text ? JSON.parse(text) : null; } catch { return text; }
}

// A human-readable message from an error body: FastAPI's {"detail": ...} or our {"message": ...}.
export function bodyMessage(body, fallback) {
  if (body == null) return fallback;
  if (typeof body === 'string') return body || fallback;
  if (typeof body.message === 'string') return body.message;
  if (typeof body.detail === 'string') return body.detail;
  if (Array.isArray(body.detail)) return body.detail.map((d) => d.msg ?? JSON.stringify(d)).join('; ');
  if (body.detail && typeof body.detail.message === 'string') return body.detail.message;
  return fallback;
}

export class PadApi {
  constructor(base = '') {
    this.base = base;
  }

  async get(path, params = {}) {
    const q = new URLSearchParams();
    for (const [k, v] of Object.entries(params)) if (v !== undefined && v !== null && v !== '') q.set(k, v);
    const url = `${this.base}${path}${q.toString() ? '?' + q : ''}`;
    const resp = await fetch(url, { cache: 'no-store' });
    const body = await readBody(resp);
    if (!resp.ok) throw new ApiError(resp.status, bodyMessage(body, `${path}: HTTP ${resp.status}`));
    return body;
  }

  // Returns {status, ok, message}; never throws for HTTP errors so the page can show the answer.
  async post(path, payload, token) {
    const headers = { 'Content-Type': 'application/json' };
    if (token) headers.Authorization = `Bearer ${token}`;
    let resp;
    try {
      resp = await fetch(`${this.base}${path}`, { method: 'POST', headers, body: JSON.stringify(payload ?? {}) });
    } catch (exc) {
      return { status: 0, ok: false, message: `the pad did not answer (${exc.message})` };
    }
    const body = await readBody(resp);
    const ok = resp.ok && !(body && body.ok === false);
    return { status: resp.status, ok, message: bodyMessage(body, ok ? 'done' : `HTTP ${resp.status}`) };
  }

  async checkToken(token) {
    let resp;
    try {
      resp = await fetch(`${this.base}/api/auth/check`, { headers: { Authorization: `Bearer ${token}` }, cache: 'no-store' });
    } catch (exc) {
      return { status: 0, ok: false, message: `the pad did not answer (${exc.message})` };
    }
    const body = await readBody(resp);
    return { status: resp.status, ok: resp.ok, message: bodyMessage(body, `HTTP ${resp.status}`),
             name: body?.name, role: body?.role };
  }
}

// The live feed: {"type":"status","status":{...}}, {"type":"event", ...} and {"type":"vehicle",
// "vehicle":{...}} (the session holder's own state). Reconnects by itself
// with a short back-off (at most MAX_BACKOFF_MS), so a restarted pad is picked up within seconds.
export const MAX_BACKOFF_MS = 2000;

export class LiveFeed {
  constructor({ url, onStatus, onEvent, onVehicle = () => {}, onConnection }) {
    this.url = url;
    this.onStatus = onStatus;
    this.onEvent = onEvent;
    this.onVehicle = onVehicle;
    this.onConnection = onConnection;
    this.attempt = 0;
    this.ws = null;
    this.timer = null;
  }

  start() {
    this._open();
  }

  _open() {
    let ws;
    try {
      ws = new WebSocket(this.url);
    } catch (exc) {
      this._scheduleRetry(String(exc));
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.attempt = 0;
      this.lastMessageAt = performance.now();
      this.onConnection(true, null);
    };
    ws.onmessage = (ev) => {
      this.lastMessageAt = performance.now();
      let msg;
      try { msg = JSON.parse(ev.data); } catch { return; }
      if (!msg || typeof msg !== 'object') return;
      if (msg.type === 'status' && msg.status) this.onStatus(msg.status);
      else if (msg.type === 'event') this.onEvent(msg.event ?? msg);
      else if (msg.type === 'vehicle') this.onVehicle(msg.vehicle ?? null);
    };
    ws.onclose = () => {
      if (this.ws !== ws) return;
      this.ws = null;
      this._scheduleRetry('connection closed');
    };
    ws.onerror = () => { /* onclose follows and schedules the retry */ };
  }

  // Give up on a connection that went silent (a frozen service or a dead link may never close
  // the socket): drop it and reconnect, which also shows the disconnected banner meanwhile.
  reset(why) {
    const ws = this.ws;
    this.ws = null;
    if (ws) {
      ws.onopen = ws.onmessage = ws.onclose = ws.onerror = null;
      try { ws.close(); } catch { /* already closing */ }
    }
    this._scheduleRetry(why);
  }

  _scheduleRetry(why) {
    this.attempt += 1;
    const delay = Math.min(MAX_BACKOFF_MS, 250 * 2 ** Math.min(this.attempt - 1, 4));
    this.onConnection(false, { attempt: this.attempt, delayMs: delay, why });
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this._open(), delay);
  }
}

// Operator login and controls. The token lives in sessionStorage only (gone when the tab
// closes). Controls are not in the page at all until the pad has accepted the token
// (GET /api/auth/check); every action asks for confirmation and shows the pad's answer.
// While logged in, each control shows the pad's current setting (GET /api/controls, after
// every action and every few seconds, since another operator may change it), and the button
// that would set what is already set is disabled.

const TOKEN_KEY = 'tland.operatorToken';
const CONTROLS_POLL_MS = 3000;

export class Operator {
  constructor({ api, form, input, nameInput, loginResult, slot, template, result, dialog, onAction, getStatus }) {
    Object.assign(this, { api, form, input, nameInput, loginResult, slot, template, result, dialog, onAction, getStatus });
    this.token = null;
    // A named account sends NAME:TOKEN (pad_service/operators.py); no name: the pad's single token.
    form.addEventListener('submit', (ev) => {
      ev.preventDefault();
      const name = nameInput ? nameInput.value.trim() : '';
      const token = input.value.trim();
      if (token) this.login(name ? `${name}:${token}` : token);
    });
    const saved = sessionStorage.getItem(TOKEN_KEY);
    if (saved) this.login(saved, { quiet: true });
  }

  async login(token, { quiet = false } = {}) {
    if (!token) return;
    this.loginResult.className = 'small';
    this.loginResult.textContent = 'checking token…';
    const r = await this.api.checkToken(token);
    const named = token.includes(':');
    if (r.ok) {
      this.token = token;
      sessionStorage.setItem(TOKEN_KEY, token);
      this.input.value = '';
      this.form.hidden = true;
      this.loginResult.className = 'small result-ok';
      const who = r.name ?? 'operator';
      if (r.role === 'viewer') {
        this.loginResult.textContent = `✔ Logged in as ${who} (viewer): watching only, no controls.`;
        this._showLogoutOnly();
      } else {
        this.loginResult.textContent = `✔ Logged in as ${who}.`;
        this._showControls();
      }
    } else {
      this.logout({ keepMessage: true });
      this.loginResult.className = 'small result-bad';
      this.loginResult.textContent = r.status === 403
        ? (named ? '✖ Refused: wrong operator name or token.' : '✖ Token refused: this is not the operator token.')
        : r.status === 401 ? `✖ Token refused (${r.message}).` : `✖ Could not log in: ${r.message}`;
      if (quiet && r.status === 0) this.loginResult.textContent = '';
    }
  }

  logout({ keepMessage = false } = {}) {
    this.token = null;
    clearInterval(this._poll);
    this._poll = null;
    sessionStorage.removeItem(TOKEN_KEY);
    this.slot.replaceChildren();
    this.form.hidden = false;
    this.result.textContent = '';
    if (!keepMessage) {
      this.loginResult.className = 'small';
      this.loginResult.textContent = 'Logged out.';
    }
  }

  _showLogoutOnly() {
    const b = document.createElement('button');
    b.id = 'logout-button';
    b.type = 'button';
    b.textContent = 'Log out';
    b.addEventListener('click', () => { this.logout(); this.input.focus(); });
    this.slot.replaceChildren(b);
  }

  _showControls() {
    const node = this.template.content.cloneNode(true);
    this.slot.replaceChildren(node);
    const root = this.slot;
    root.querySelector('#logout-button').addEventListener('click', () => { this.logout(); this.input.focus(); });
    for (const b of root.querySelectorAll('button[data-control]')) {
      b.addEventListener('click', () => this._fromButton(b));
    }
    const contrast = root.querySelector('#contrast-input');
    const st = this.getStatus();
    const current = st?.markers?.find((m) => m.enabled)?.target_contrast_k ?? st?.markers?.[0]?.target_contrast_k;
    if (typeof current === 'number') contrast.value = Math.abs(current).toFixed(1);
    root.querySelector('#contrast-form').addEventListener('submit', (ev) => {
      ev.preventDefault();
      const k = Number(contrast.value);
      if (!Number.isFinite(k) || k <= 0) {
        this._show(false, 'Enter a contrast target in kelvin, above 0.');
        return;
      }
      this.act('contrast', { contrast_k: k }, `Set the contrast target of every marker to ${k.toFixed(1)} K? ` +
        'The pad may leave READY while the markers settle.');
    });
    this.refreshControls();
    clearInterval(this._poll);
    this._poll = setInterval(() => this.refreshControls(), CONTROLS_POLL_MS);
  }

  // The pad's current settings into the controls (a failed fetch leaves them as they were,
  // marked as not current).
  async refreshControls() {
    const root = this.slot;
    if (!this.token || !root.querySelector('#controls')) return;
    let c;
    try {
      c = await this.api.get('/api/controls');
    } catch (exc) {
      for (const el of root.querySelectorAll('.setting')) el.dataset.stale = 'true';
      return;
    }
    const show = (what, on, onText, offText) => {
      const el = root.querySelector(`#${what}-setting`);
      el.dataset.on = String(on);
      el.dataset.stale = 'false';
      el.textContent = `(now ${on ? onText : offText})`;
      for (const b of root.querySelectorAll(`button[data-control="${what}"]`)) {
        const same = (b.dataset.on === 'true') === on;
        b.disabled = same;
        b.title = same ? `already ${on ? onText : offText}` : '';
      }
    };
    show('heating', c.heating_on, 'on', 'off');
    show('standby', c.standby, 'in standby', 'not in standby');
    const k = root.querySelector('#contrast-setting');
    k.dataset.stale = 'false';
    k.dataset.k = String(c.contrast_target_k);
    k.textContent = `(now ${Number(c.contrast_target_k).toFixed(1)} K${c.contrast_target_is_default ? ', the default' : ''})`;
  }

  _fromButton(b) {
    const what = b.dataset.control;
    if (what === 'clear-faults') {
      this.act('clear-faults', {}, 'Clear the latched firmware faults? A fault whose cause persists latches again.');
      return;
    }
    const on = b.dataset.on === 'true';
    const text = {
      'heating:true': 'Turn heating on? The markers will draw power and warm towards their target.',
      'heating:false': 'Turn heating OFF? The pad will not be ready for landings until it is turned on and warm again.',
      'standby:true': 'Put the pad in standby? It stops heating and is not ready for landings.',
      'standby:false': 'Leave standby? The pad starts warming again.',
    }[`${what}:${on}`];
    this.act(what, { on }, text);
  }

  confirm(text) {
    return new Promise((resolve) => {
      this.dialog.querySelector('#confirm-text').textContent = text;
      const done = () => { this.dialog.removeEventListener('close', done); resolve(this.dialog.returnValue === 'ok'); };
      this.dialog.returnValue = 'cancel';
      this.dialog.addEventListener('close', done);
      this.dialog.showModal();
      this.dialog.querySelector('#confirm-cancel').focus();
    });
  }

  async act(what, payload, question) {
    if (!this.token) return;
    if (!(await this.confirm(question))) {
      this._show(null, `Cancelled: ${what} not sent.`);
      return;
    }
    this._show(null, `Sending ${what}…`);
    const r = await this.api.post(`/api/control/${what}`, payload, this.token);
    if (r.status === 401 || r.status === 403) {
      this.logout({ keepMessage: true });
      this.loginResult.className = 'small result-bad';
      this.loginResult.textContent = '✖ The pad no longer accepts this token. Log in again.';
    }
    this._show(r.ok, r.ok ? `✔ ${what}: ${r.message}` : `✖ ${what} refused: ${r.message}`);
    this.refreshControls();
    this.onAction?.(what, r);
  }

  _show(ok, text) {
    this.result.className = `small ${ok === true ? 'result-ok' : ok === false ? 'result-bad' : ''}`;
    this.result.textContent = text;
  }
}

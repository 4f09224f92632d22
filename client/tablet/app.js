'use strict';
(() => {
  const canvas = document.getElementById('view');
  const ctx = canvas.getContext('2d');
  const nameInput = document.getElementById('name');
  const teachButton = document.getElementById('teach');
  const feedback = document.getElementById('feedback');
  const frozenTag = document.getElementById('frozen');
  const noSignal = document.getElementById('nosignal');
  const conn = document.getElementById('conn');
  const objectList = document.getElementById('objects');
  const emptyNote = document.getElementById('empty');

  // The same palette as the server-side annotations (core/viz ColorForId), BGR -> RGB.
  const PALETTE_BGR = [[60,60,230],[80,200,60],[230,150,40],[40,200,230],[200,80,200],
                       [200,200,60],[120,80,240],[60,160,160],[160,100,60],[100,220,160]];
  const colorForId = (id) => { const c = PALETTE_BGR[Math.abs(id) % PALETTE_BGR.length];
                               return `rgb(${c[2]},${c[1]},${c[0]})`; };

  // State, also exposed for tests and debugging as window.reacq.
  const state = {
    live: null,        // latest frame metadata from the gateway
    shown: null,       // frame metadata on screen
    shownImage: null,  // its decoded image
    frozen: null,      // frame metadata the lasso is drawn on (display paused)
    lasso: [],         // image px
    drawing: false,
    objects: [],
    drawnFrames: 0,
    lastDrawn: null,   // {frame_id, detections: [{object_id, name, polygon, color}]}
    taught: [],
    armedDelete: null, // {id, until}: the first of the two clicks that delete an object
  };
  window.reacq = state;

  function setFeedback(kind, text, hint) {
    feedback.className = kind;
    feedback.textContent = text;
    if (hint) {
      const h = document.createElement('span');
      h.className = 'hint';
      h.textContent = hint;
      feedback.appendChild(h);
    }
  }

  // ---- login: the token is asked once and kept in sessionStorage (this tab only); the gateway
  // answers with a session cookie and the CSRF token sent with every change.
  const LOGIN_KEY = 'reacq-login-token';
  let csrf = null;
  let loginWaiters = [];
  const loginBox = document.getElementById('login');
  const loginInput = document.getElementById('login-token');
  const loginError = document.getElementById('login-error');

  async function login(token) {
    const res = await fetch('/api/login', { method: 'POST', headers: { 'Content-Type': 'application/json' },
                                            body: JSON.stringify({ token }), cache: 'no-store' });
    let data = null;
    try { data = await res.json(); } catch (e) { data = null; }
    if (!res.ok || !data || !data.csrf) {
      throw (data && data.error) || { code: 'HTTP_' + res.status, message: res.statusText };
    }
    csrf = data.csrf;
    sessionStorage.setItem(LOGIN_KEY, token);
    loginBox.hidden = true;
    const waiters = loginWaiters;
    loginWaiters = [];
    waiters.forEach((w) => w());
  }

  // Resolves once logged in (asks for the token unless the stored one still works). One login
  // at a time: concurrent callers share it, so the cookie and the CSRF token stay a pair.
  let loginPromise = null;
  function loggedIn() {
    if (csrf) return Promise.resolve();
    if (!loginPromise) {
      loginPromise = new Promise((resolve) => {
        loginWaiters.push(resolve);
        const stored = sessionStorage.getItem(LOGIN_KEY);
        if (stored) {
          login(stored).catch(() => { sessionStorage.removeItem(LOGIN_KEY); showLogin(''); });
        } else {
          showLogin('');
        }
      }).finally(() => { loginPromise = null; });
    }
    return loginPromise;
  }

  function showLogin(message) {
    csrf = null;
    loginError.textContent = message;
    loginBox.hidden = false;
    loginInput.focus();
  }

  document.getElementById('loginform').addEventListener('submit', async (ev) => {
    ev.preventDefault();
    try {
      await login(loginInput.value.trim());
      loginInput.value = '';
    } catch (e) {
      loginError.textContent = `${e.message || 'login failed'} [${e.code || ''}]`;
    }
  });

  async function api(method, path, body, retried) {
    let res;
    const headers = {};
    const sentCsrf = csrf;
    if (body) headers['Content-Type'] = 'application/json';
    if (sentCsrf) headers['X-CSRF-Token'] = sentCsrf;
    try {
      res = await fetch(path, { method, headers, body: body ? JSON.stringify(body) : undefined,
                                cache: 'no-store' });
    } catch (e) {
      throw { code: 'UNAVAILABLE', message: 'the tablet gateway is not reachable (' + e.message + ')',
              hint: 'Is reacq-tablet running?' };
    }
    if (res.status === 401 && !retried) {
      // The session ended (gateway restarted, expired): log in again, then retry once.
      if (csrf === sentCsrf) csrf = null;
      await loggedIn();
      return api(method, path, body, true);
    }
    let data = null;
    try { data = await res.json(); } catch (e) { data = null; }
    if (!res.ok) {
      const err = (data && data.error) || { code: 'HTTP_' + res.status, message: res.statusText };
      throw err;
    }
    return data;
  }

  // ---- drawing ---------------------------------------------------------------------------
  function render() {
    const meta = state.frozen || state.shown;
    if (!state.shownImage || !meta) return;
    if (canvas.width !== state.shownImage.naturalWidth || canvas.height !== state.shownImage.naturalHeight) {
      canvas.width = state.shownImage.naturalWidth;
      canvas.height = state.shownImage.naturalHeight;
    }
    ctx.drawImage(state.shownImage, 0, 0);
    const scale = Math.max(canvas.width, canvas.height);
    const lw = Math.max(2, scale / 320);
    const drawn = [];
    if (!state.frozen) {
      for (const d of meta.detections) {
        if (d.polygon.length < 2) continue;
        const color = colorForId(d.object_id);
        ctx.lineWidth = lw;
        ctx.strokeStyle = color;
        ctx.beginPath();
        d.polygon.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
        ctx.closePath();
        ctx.stroke();
        const label = `${d.name} ${d.confidence.toFixed(2)}${d.source === 'tracked' ? (d.bridged ? ' (tracked, bridged)' : ' (tracked)') : ''}`;
        const fontPx = Math.max(14, Math.round(scale / 45));
        ctx.font = `600 ${fontPx}px system-ui, sans-serif`;
        const top = d.polygon.reduce((a, p) => (p[1] < a[1] ? p : a));
        const w = ctx.measureText(label).width + 10;
        const x = Math.min(Math.max(0, top[0]), canvas.width - w);
        const y = Math.max(fontPx + 8, top[1] - 4);
        ctx.fillStyle = color;
        ctx.fillRect(x, y - fontPx - 6, w, fontPx + 8);
        ctx.fillStyle = '#fff';
        ctx.fillText(label, x + 5, y - 4);
        drawn.push({ object_id: d.object_id, name: d.name, polygon: d.polygon, color, line_width: lw });
      }
      state.lastDrawn = { frame_id: meta.frame_id, detections: drawn };
      state.drawnFrames++;
    }
    if (state.lasso.length > 1) {
      ctx.lineWidth = lw;
      ctx.setLineDash([lw * 3, lw * 2]);
      ctx.strokeStyle = '#ffeb3b';
      ctx.fillStyle = 'rgba(255,235,59,0.18)';
      ctx.beginPath();
      state.lasso.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
      if (!state.drawing) ctx.closePath();
      ctx.fill();
      ctx.stroke();
      ctx.setLineDash([]);
    }
  }

  // ---- live frames (long-poll, latest wins) ------------------------------------------------
  function loadImage(src) {
    return new Promise((resolve, reject) => {
      const img = new Image();
      img.onload = () => resolve(img);
      img.onerror = () => reject(new Error('image ' + src));
      img.src = src;
    });
  }

  let version = 0;
  async function pollFrames() {
    for (;;) {
      try {
        const data = await api('GET', `/api/frame?after=${version}&wait_ms=5000`);
        const watch = data.feed && data.feed.watch || '';
        conn.textContent = watch;
        conn.className = watch.startsWith('watching') ? '' : 'bad';
        if (!data.frame) continue;
        version = data.frame.version;
        state.live = data.frame;
        if (!data.frame.has_image) continue;
        if (state.frozen) continue;  // keep the frame the person is drawing on
        let img;
        try { img = await loadImage(`/api/frame/${data.frame.frame_id}.jpg`); } catch (e) { continue; }
        if (state.frozen) continue;
        state.shown = data.frame;
        state.shownImage = img;
        noSignal.style.display = 'none';
        render();
      } catch (e) {
        conn.textContent = e.message || 'gateway unreachable';
        conn.className = 'bad';
        await new Promise((r) => setTimeout(r, 1000));
      }
    }
  }

  // ---- the lasso (pointer events: touch, pen and mouse alike) -------------------------------
  function toImage(ev) {
    const r = canvas.getBoundingClientRect();
    return [Math.min(canvas.width, Math.max(0, (ev.clientX - r.left) * canvas.width / r.width)),
            Math.min(canvas.height, Math.max(0, (ev.clientY - r.top) * canvas.height / r.height))];
  }

  canvas.addEventListener('pointerdown', (ev) => {
    if (!state.shown) { setFeedback('error', 'No camera image yet.', 'Wait for the first frame, then draw.'); return; }
    ev.preventDefault();
    canvas.setPointerCapture(ev.pointerId);
    state.drawing = true;
    state.frozen = state.shown;  // teach on exactly the frame on screen
    state.lasso = [toImage(ev)];
    frozenTag.textContent = `frame ${state.frozen.frame_id} — paused while you teach`;
    frozenTag.className = 'on';
    render();
  });
  canvas.addEventListener('pointermove', (ev) => {
    if (!state.drawing) return;
    ev.preventDefault();
    const events = ev.getCoalescedEvents ? ev.getCoalescedEvents() : [ev];
    for (const e of events.length ? events : [ev]) {
      const p = toImage(e);
      const last = state.lasso[state.lasso.length - 1];
      if (Math.hypot(p[0] - last[0], p[1] - last[1]) >= 2) state.lasso.push(p);
    }
    render();
  });
  const finish = (ev) => {
    if (!state.drawing) return;
    state.drawing = false;
    if (ev && canvas.hasPointerCapture && canvas.hasPointerCapture(ev.pointerId)) canvas.releasePointerCapture(ev.pointerId);
    state.lasso = cleanLasso(state.lasso);
    render();
    if (state.lasso.length < 3) {
      setFeedback('error', 'That lasso is too small.', 'Draw a loop all around the object.');
    } else {
      setFeedback('', `Lasso of ${state.lasso.length} points on frame ${state.frozen.frame_id}. Name the object and press Teach.`);
      nameInput.focus();
    }
    updateButtons();
  };
  canvas.addEventListener('pointerup', finish);
  canvas.addEventListener('pointercancel', finish);

  // Simplifies a freehand loop: thins points (Douglas-Peucker, 1.5 px), and when the end
  // overshoots the start (the loop crosses itself) keeps the largest closed loop.
  function cleanLasso(points) {
    if (points.length < 3) return points;
    let pts = simplify(points, 1.5);
    // The loop closes by itself: cut the path where it first comes back near its start, after
    // having gone away from it (an end that retraces the start would touch it).
    const r = Math.max(8, 0.02 * Math.hypot(canvas.width, canvas.height));
    let away = 0;
    for (let k = 1; k < pts.length; k++) {
      const d = Math.hypot(pts[k][0] - pts[0][0], pts[k][1] - pts[0][1]);
      away = Math.max(away, d);
      if (k >= 3 && away > 4 * r && d < r) { pts = pts.slice(0, k); break; }
    }
    while (pts.length > 3 && Math.hypot(pts[pts.length - 1][0] - pts[0][0], pts[pts.length - 1][1] - pts[0][1]) < 1) pts.pop();
    for (let guard = 0; guard < 50; guard++) {
      const hit = firstCrossing(pts);
      if (!hit) break;
      const { i, j, p } = hit;  // segment i (pts[i]->pts[i+1]) crosses segment j
      const inner = [p].concat(pts.slice(i + 1, j + 1));
      const outer = pts.slice(0, i + 1).concat([p], pts.slice(j + 1));
      pts = Math.abs(area(inner)) >= Math.abs(area(outer)) ? inner : outer;
    }
    if (pts.length > 400) pts = simplify(pts, 3);
    const out = [];
    for (const [x, y] of pts) {
      const q = [Math.round(x * 10) / 10, Math.round(y * 10) / 10];
      const last = out[out.length - 1];
      if (!last || Math.hypot(q[0] - last[0], q[1] - last[1]) >= 0.5) out.push(q);
    }
    return out;
  }
  function area(p) { let a = 0; for (let k = 0; k < p.length; k++) { const [x1, y1] = p[k], [x2, y2] = p[(k + 1) % p.length]; a += x1 * y2 - x2 * y1; } return a / 2; }
  function simplify(p, eps) {
    if (p.length < 3) return p.slice();
    const keep = new Array(p.length).fill(false);
    keep[0] = keep[p.length - 1] = true;
    const stack = [[0, p.length - 1]];
    while (stack.length) {
      const [a, b] = stack.pop();
      let best = -1, bestD = eps;
      for (let k = a + 1; k < b; k++) {
        const d = segDist(p[k], p[a], p[b]);
        if (d > bestD) { bestD = d; best = k; }
      }
      if (best >= 0) { keep[best] = true; stack.push([a, best], [best, b]); }
    }
    return p.filter((_, k) => keep[k]);
  }
  function segDist(q, a, b) {
    const dx = b[0] - a[0], dy = b[1] - a[1];
    const L = dx * dx + dy * dy;
    let t = L ? ((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / L : 0;
    t = Math.max(0, Math.min(1, t));
    return Math.hypot(q[0] - a[0] - t * dx, q[1] - a[1] - t * dy);
  }
  function firstCrossing(p) {
    const n = p.length;
    for (let i = 0; i < n; i++) {
      const a = p[i], b = p[(i + 1) % n];
      for (let j = i + 2; j < n; j++) {
        if (i === 0 && j === n - 1) continue;  // adjacent through the closing edge
        const c = p[j], d = p[(j + 1) % n];
        const x = intersect(a, b, c, d);
        if (x) return { i, j, p: x };
      }
    }
    return null;
  }
  function intersect(a, b, c, d) {
    const r = [b[0] - a[0], b[1] - a[1]], s = [d[0] - c[0], d[1] - c[1]];
    const den = r[0] * s[1] - r[1] * s[0];
    if (Math.abs(den) < 1e-12) return null;
    const t = ((c[0] - a[0]) * s[1] - (c[1] - a[1]) * s[0]) / den;
    const u = ((c[0] - a[0]) * r[1] - (c[1] - a[1]) * r[0]) / den;
    if (t <= 0 || t >= 1 || u <= 0 || u >= 1) return null;
    return [a[0] + t * r[0], a[1] + t * r[1]];
  }

  function clearLasso() {
    state.lasso = [];
    state.drawing = false;
    state.frozen = null;
    frozenTag.className = '';
    render();
    updateButtons();
  }
  document.getElementById('clear').addEventListener('click', () => { clearLasso(); setFeedback('', 'Cleared. Draw a loop around an object.'); });

  function updateButtons() {
    teachButton.disabled = !(state.frozen && state.lasso.length >= 3 && nameInput.value.trim());
  }
  nameInput.addEventListener('input', updateButtons);

  // ---- teach ---------------------------------------------------------------------------------
  document.getElementById('teachform').addEventListener('submit', async (ev) => {
    ev.preventDefault();
    const name = nameInput.value.trim();
    if (!state.frozen || state.lasso.length < 3) { setFeedback('error', 'Draw a loop around the object first.'); return; }
    if (!name) { setFeedback('error', 'The object needs a name.', 'Type it, or press the microphone and say it.'); return; }
    teachButton.disabled = true;
    setFeedback('', `Teaching “${name}”…`);
    try {
      const r = await api('POST', '/api/teach', {
        frame_id: state.frozen.frame_id, polygon: state.lasso, name,
        add_view_to_existing: document.getElementById('addview').checked });
      state.taught.push({ name: r.object.name, id: r.object.id, frame_id: r.frame_id });
      setFeedback('ok', `Taught “${r.object.name}” (object ${r.object.id}, ${r.num_keypoints} keypoints, ${r.object.views} view${r.object.views === 1 ? '' : 's'}).`,
                  'It is outlined whenever the camera sees it.');
      nameInput.value = '';
      clearLasso();
      refreshObjects();
    } catch (e) {
      setFeedback('error', `Could not teach “${name}”: ${e.message} [${e.code}]`, e.hint || '');
      updateButtons();
    }
  });

  // ---- speech (where the browser offers it) -----------------------------------------------------
  const Speech = window.SpeechRecognition || window.webkitSpeechRecognition;
  if (Speech) {
    const mic = document.getElementById('mic');
    mic.hidden = false;
    mic.addEventListener('click', () => {
      const rec = new Speech();
      rec.lang = navigator.language || 'en-US';
      rec.interimResults = false;
      rec.maxAlternatives = 1;
      mic.disabled = true;
      setFeedback('', 'Listening… say the name of the object.');
      rec.onresult = (e) => { nameInput.value = e.results[0][0].transcript.trim(); updateButtons(); setFeedback('', `Heard “${nameInput.value}”. Press Teach.`); };
      rec.onerror = (e) => setFeedback('error', 'Speech recognition failed: ' + e.error, 'Type the name instead.');
      rec.onend = () => { mic.disabled = false; };
      rec.start();
    });
  }

  // ---- the object list ----------------------------------------------------------------------------
  function ago(ns) {
    const s = (Date.now() * 1e6 - ns) / 1e9;
    if (s < 0) return 'just now';
    if (s < 90) return `${Math.round(s)} s ago`;
    if (s < 5400) return `${Math.round(s / 60)} min ago`;
    return `${Math.round(s / 3600)} h ago`;
  }

  const armedFor = (id) => state.armedDelete !== null && state.armedDelete.id === id &&
      Date.now() < state.armedDelete.until;
  function showArmed(button, armed) {
    if (armed) button.dataset.armed = '1'; else delete button.dataset.armed;
    button.textContent = armed ? 'Really delete?' : 'Delete';
  }

  function renderObjects() {
    const editing = objectList.querySelector('input.rename');
    if (editing) return;  // do not pull the list from under a rename in progress
    objectList.textContent = '';
    emptyNote.style.display = state.objects.length ? 'none' : '';
    for (const o of state.objects) {
      const li = document.createElement('li');
      li.dataset.id = o.id;
      li.dataset.name = o.name;
      const row = document.createElement('div');
      row.className = 'row';
      const sw = document.createElement('span');
      sw.className = 'swatch';
      sw.style.background = colorForId(o.id);
      const nm = document.createElement('span');
      nm.className = 'name';
      nm.textContent = o.name;
      row.append(sw, nm);
      const meta = document.createElement('div');
      meta.className = 'meta';
      meta.textContent = `#${o.id} · ${o.views} view${o.views === 1 ? '' : 's'} · ` +
          (o.trackable_only ? 'trackable only (too few keypoints to find again after it leaves the view) · ' : '') +
          (o.last_seen ? `seen ${ago(o.last_seen.timestamp_ns)} by ${o.last_seen.camera_id}` : 'not seen since taught');
      const actions = document.createElement('div');
      actions.className = 'actions';
      const rename = document.createElement('button');
      rename.textContent = 'Rename';
      rename.className = 'rename-btn';
      rename.addEventListener('click', () => startRename(li, o));
      const del = document.createElement('button');
      del.className = 'delete-btn';
      // Two clicks delete: the first arms the button for 4 s. The armed state lives in `state`, not
      // in the button, so the periodic refresh (which rebuilds the list) does not disarm it between
      // the two clicks.
      showArmed(del, armedFor(o.id));
      del.addEventListener('click', () => {
        if (armedFor(o.id)) {
          state.armedDelete = null;
          deleteObject(o);
          return;
        }
        const prev = state.armedDelete &&
            objectList.querySelector(`li[data-id="${state.armedDelete.id}"] .delete-btn`);
        if (prev) showArmed(prev, false);
        state.armedDelete = { id: o.id, until: Date.now() + 4000 };
        showArmed(del, true);
        setTimeout(() => {
          if (armedFor(o.id)) return;  // armed again since
          const cur = objectList.querySelector(`li[data-id="${o.id}"] .delete-btn`);
          if (cur) showArmed(cur, false);
        }, 4000);
      });
      actions.append(rename, del);
      li.append(row, meta, actions);
      objectList.appendChild(li);
    }
  }

  function startRename(li, o) {
    const row = li.querySelector('.row');
    const input = document.createElement('input');
    input.className = 'rename';
    input.value = o.name;
    const ok = document.createElement('button');
    ok.textContent = 'Save';
    ok.className = 'save-btn';
    const cancel = document.createElement('button');
    cancel.textContent = 'Cancel';
    row.querySelector('.name').replaceWith(input);
    const actions = li.querySelector('.actions');
    actions.textContent = '';
    actions.append(ok, cancel);
    input.focus();
    input.select();
    const save = async () => {
      const name = input.value.trim();
      try {
        const r = await api('POST', `/api/objects/${o.id}/rename`, { name });
        setFeedback('ok', `Renamed “${o.name}” to “${r.object.name}”.`);
        input.remove();
        refreshObjects();
      } catch (e) {
        setFeedback('error', `Could not rename “${o.name}”: ${e.message} [${e.code}]`, e.hint || '');
      }
    };
    ok.addEventListener('click', save);
    input.addEventListener('keydown', (e) => { if (e.key === 'Enter') { e.preventDefault(); save(); } if (e.key === 'Escape') { input.remove(); renderObjects(); } });
    cancel.addEventListener('click', () => { input.remove(); renderObjects(); });
  }

  async function deleteObject(o) {
    try {
      await api('DELETE', `/api/objects/${o.id}`);
      setFeedback('ok', `Deleted “${o.name}”.`);
    } catch (e) {
      setFeedback('error', `Could not delete “${o.name}”: ${e.message} [${e.code}]`, e.hint || '');
    }
    refreshObjects();
  }

  async function refreshObjects() {
    try {
      const r = await api('GET', '/api/objects');
      state.objects = r.objects;
      renderObjects();
    } catch (e) {
      conn.textContent = `object list: ${e.message}`;
      conn.className = 'bad';
    }
  }

  // ---- start -----------------------------------------------------------------------------------------
  window.reacqLoggedIn = () => csrf !== null;
  window.reacqRefreshObjects = () => refreshObjects();  // what the 3 s timer does, for tests
  loggedIn().then(start);
  function start() {
  api('GET', '/api/status').then((s) => {
    document.getElementById('camera').textContent = `camera “${s.camera_id}”`;
    if (!s.server_reachable) {
      setFeedback('error', `The reacq-server at ${s.server} is not reachable: ${s.server_error}`, 'Start reacq-server, then reload.');
    }
  }).catch(() => {});
  refreshObjects();
  setInterval(refreshObjects, 3000);
  pollFrames();
  }
})();

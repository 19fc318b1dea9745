// The arm-cli live page: a 3-D view of the arm from the run's /tf frames (a 2-D canvas with
// a perspective projection, orbit and zoom), scrolling plots of the joints, the camera image
// with its detections. Fed by /events (live) or /recording (replay). No dependencies.
'use strict';

const JOINT_COLOURS = ['#4fc3f7', '#aed581', '#ffb74d', '#f06292'];
const ARM_COLOUR = [255, 140, 0];
const KEEP_MS = 30000; // live history kept
const PLOT_MS = 10000; // plot window
const HANDLE_PX = 14; // radius of the tip's handle when the page's hand is open

const S = {
  mode: null, session: null, info: null, connected: false,
  tfs: {}, // static frames: child -> [parent, p, q]
  hist: { js: [], jc: [], tf: [], tip: [], img: [], ann: [], health: [] },
  cycles: 0, now: 0, lat: [], lastLatT: -1, shown: null, dirty: true, draws: 0,
  view: { az: -2.3, el: 0.45, dist: 0.75, target: [0.11, 0, 0.09] },
  player: { playing: false, speed: 1, start: 0, end: 0, cur: 0, last: null },
  imgShown: null,
  hand: { open: false, drag: null, inFlight: false, next: null, sent: 0, refused: null },
};

const $ = (id) => document.getElementById(id);

// ---------- maths ----------
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const norm = (a) => { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; };
function qrot(q, v) { // rotate v by unit quaternion q = [x, y, z, w]
  const u = [q[0], q[1], q[2]], w = q[3];
  const t = cross(u, v).map((c) => 2 * c);
  const c2 = cross(u, t);
  return [v[0] + w * t[0] + c2[0], v[1] + w * t[1] + c2[1], v[2] + w * t[2] + c2[2]];
}
function qmul(a, b) {
  return [
    a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1],
    a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
    a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3],
    a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2],
  ];
}

// Last element of a stamp-sorted array with t <= time, or null.
function at(arr, time) {
  let lo = 0, hi = arr.length - 1, best = -1;
  while (lo <= hi) {
    const mid = (lo + hi) >> 1;
    if (arr[mid].t <= time) { best = mid; lo = mid + 1; } else { hi = mid - 1; }
  }
  return best;
}

// ---------- scene ----------
function camera(W, H) {
  const v = S.view;
  const eye = [
    v.target[0] + v.dist * Math.cos(v.el) * Math.cos(v.az),
    v.target[1] + v.dist * Math.cos(v.el) * Math.sin(v.az),
    v.target[2] + v.dist * Math.sin(v.el),
  ];
  const f = norm(sub(v.target, eye));
  const r = norm(cross(f, [0, 0, 1]));
  const u = cross(r, f);
  const focal = H / (2 * Math.tan((45 * Math.PI) / 360));
  return { eye, f, r, u, focal, W, H };
}
function proj(c, p) {
  const d = sub(p, c.eye);
  const z = Math.max(dot(d, c.f), 1e-4);
  return [c.W / 2 + (c.focal * dot(d, c.r)) / z, c.H / 2 - (c.focal * dot(d, c.u)) / z];
}

// World poses of every frame at the display time: {name: [p, q]}.
function worldFrames() {
  const local = Object.assign({}, S.tfs);
  const i = at(S.hist.tf, S.now);
  if (i >= 0) for (const [parent, child, p, q] of S.hist.tf[i].f) local[child] = [parent, p, q];
  const world = { base_link: [[0, 0, 0], [0, 0, 0, 1]] };
  const resolve = (name, depth) => {
    if (world[name]) return world[name];
    const l = local[name];
    if (!l || depth > 32) return null;
    const parent = resolve(l[0], depth + 1);
    if (!parent) return null;
    const [pp, pq] = parent;
    const p = qrot(pq, l[1]);
    world[name] = [[pp[0] + p[0], pp[1] + p[1], pp[2] + p[2]], qmul(pq, l[2])];
    return world[name];
  };
  for (const name of Object.keys(local)) resolve(name, 0);
  return { world, local };
}

function line(ctx, c, a, b, colour, width) {
  const [x0, y0] = proj(c, a), [x1, y1] = proj(c, b);
  ctx.strokeStyle = colour; ctx.lineWidth = width;
  ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.stroke();
}
function polyline(ctx, c, pts, colour, width) {
  if (pts.length < 2) return;
  ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.beginPath();
  pts.forEach((p, k) => { const [x, y] = proj(c, p); if (k) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
  ctx.stroke();
}

function drawTable(ctx, c) {
  const z = S.info ? S.info.table_z : 0;
  ctx.globalAlpha = 0.5;
  for (let k = 0; k <= 10; k++) {
    const x = -0.1 + k * 0.04, y = -0.2 + k * 0.04;
    line(ctx, c, [x, -0.2, z], [x, 0.2, z], '#3a414d', 1);
    line(ctx, c, [-0.1, y, z], [0.3, y, z], '#3a414d', 1);
  }
  ctx.globalAlpha = 1;
  line(ctx, c, [0, 0, z], [0.05, 0, z], '#e53935', 2);
  line(ctx, c, [0, 0, z], [0, 0.05, z], '#43a047', 2);
}

function drawFrustum(ctx, c, pose) {
  const cam = S.info && S.info.camera;
  if (!cam) return;
  const d = 0.06;
  const corners = [[0, 0], [cam.w, 0], [cam.w, cam.h], [0, cam.h]].map(([u, v]) => {
    const local = [((u - cam.cx) / cam.fx) * d, ((v - cam.cy) / cam.fy) * d, d];
    const p = qrot(pose[1], local);
    return [pose[0][0] + p[0], pose[0][1] + p[1], pose[0][2] + p[2]];
  });
  for (const k of corners) line(ctx, c, pose[0], k, '#64b5f6', 1);
  polyline(ctx, c, corners.concat([corners[0]]), '#64b5f6', 1);
}

function tracePoints(arr, pick) {
  const end = at(arr, S.now);
  const pts = [];
  for (let k = Math.max(0, end - 6000); k <= end; k++) { const p = pick(arr[k]); if (p) pts.push(p); }
  return pts;
}

function drawScene() {
  const cv = $('scene');
  const dpr = window.devicePixelRatio || 1;
  const W = cv.clientWidth, H = cv.clientHeight;
  if (cv.width !== Math.round(W * dpr) || cv.height !== Math.round(H * dpr)) {
    cv.width = Math.round(W * dpr); cv.height = Math.round(H * dpr);
  }
  const ctx = cv.getContext('2d');
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, W, H);
  ctx.lineCap = 'round';
  const c = camera(W, H);
  drawTable(ctx, c);
  polyline(ctx, c, tracePoints(S.hist.jc, (e) => e.tip), '#66bb6a', 1.5);
  polyline(ctx, c, tracePoints(S.hist.tip, (e) => e.p), '#e040fb', 1.5);
  const { world, local } = worldFrames();
  const arm = `rgb(${ARM_COLOUR.join(',')})`;
  if (world.camera_optical) drawFrustum(ctx, c, world.camera_optical);
  // The camera's mount first, the arm's links over everything else.
  for (const cam of [true, false]) {
    for (const [child, l] of Object.entries(local)) {
      if (!world[child] || !world[l[0]] || child.startsWith('camera') !== cam) continue;
      line(ctx, c, world[l[0]][0], world[child][0], cam ? '#64b5f6' : arm, cam ? 3 : 7);
    }
  }
  for (const [name, pose] of Object.entries(world)) {
    const [x, y] = proj(c, pose[0]);
    ctx.fillStyle = name === 'stylus_tip' ? '#ff1744' : '#cfd8dc';
    ctx.beginPath(); ctx.arc(x, y, name === 'stylus_tip' ? 4 : 3, 0, 2 * Math.PI); ctx.fill();
  }
  if (S.hand.open && world.stylus_tip) { // the handle a user drags the tip by
    const [x, y] = proj(c, world.stylus_tip[0]);
    ctx.strokeStyle = '#ff1744'; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(x, y, HANDLE_PX, 0, 2 * Math.PI); ctx.stroke();
  }
  S.world = world;
}

// ---------- plots ----------
function drawPlot(id, series, unit) {
  const cv = $(id);
  const dpr = window.devicePixelRatio || 1;
  const W = cv.clientWidth, H = cv.clientHeight;
  if (cv.width !== Math.round(W * dpr)) { cv.width = Math.round(W * dpr); cv.height = Math.round(H * dpr); }
  const ctx = cv.getContext('2d');
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, W, H);
  const t1 = S.now, t0 = t1 - PLOT_MS;
  let lo = Infinity, hi = -Infinity;
  const cut = series.map(({ arr, pick }) => {
    const end = at(arr, t1), pts = [];
    for (let k = Math.max(0, at(arr, t0)); k <= end && k >= 0; k++) {
      const v = pick(arr[k]);
      if (!v) continue;
      pts.push([arr[k].t, v]);
      for (const x of v) { if (x < lo) lo = x; if (x > hi) hi = x; }
    }
    return pts;
  });
  if (!(hi > lo)) { lo -= 1; hi += 1; }
  const pad = (hi - lo) * 0.08; lo -= pad; hi += pad;
  const X = (t) => 40 + ((t - t0) / PLOT_MS) * (W - 45);
  const Y = (v) => H - 14 - ((v - lo) / (hi - lo)) * (H - 22);
  ctx.fillStyle = '#889'; ctx.font = '10px sans-serif';
  ctx.fillText(`${hi.toFixed(2)} ${unit}`, 2, 12); ctx.fillText(lo.toFixed(2), 2, H - 14);
  ctx.fillText('-10 s', 40, H - 2); ctx.fillText('now', W - 24, H - 2);
  cut.forEach((pts, s) => {
    ctx.setLineDash(series[s].dash || []);
    for (let j = 0; j < 4; j++) {
      ctx.strokeStyle = JOINT_COLOURS[j]; ctx.lineWidth = 1.2; ctx.beginPath();
      pts.forEach(([t, v], k) => { const x = X(t), y = Y(v[j]); if (k) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
      ctx.stroke();
    }
  });
  ctx.setLineDash([]);
}

// ---------- numbers ----------
function drawNumbers() {
  const ij = at(S.hist.js, S.now), ic = at(S.hist.jc, S.now);
  const js = ij >= 0 ? S.hist.js[ij] : null, jc = ic >= 0 ? S.hist.jc[ic] : null;
  const names = (S.info && S.info.joints) || ['joint1', 'joint2', 'joint3', 'joint4'];
  const rows = names.map((n, j) => {
    const q = js ? js.q[j] : NaN, c = jc ? jc.q[j] : NaN, e = js && js.e.length > j ? js.e[j] : NaN;
    const f = (x, d) => (Number.isFinite(x) ? x.toFixed(d) : '-');
    return `<tr><td style="color:${JOINT_COLOURS[j]}">${n}</td><td id="q${j + 1}">${f(q, 4)}</td>` +
      `<td id="c${j + 1}">${f(c, 4)}</td><td>${f((c - q) * 1000, 1)}</td><td>${f(e, 3)}</td></tr>`;
  });
  $('joints').innerHTML = rows.join('');
  S.shown = js ? { ns: js.ns, t: js.t, q: js.q.slice() } : null;
  if (js && S.usableMs === undefined) S.usableMs = performance.now(); // since navigation start
  $('cycle').textContent = S.mode === 'replay' ? `${ij + 1}/${S.hist.js.length}` : String(S.cycles);
  if (ij > 0) {
    const k0 = Math.max(0, at(S.hist.js, S.now - 1000));
    const n = ij - k0, span = S.hist.js[ij].t - S.hist.js[k0].t;
    $('rate').textContent = span > 0 ? ((n * 1000) / span).toFixed(1) : '-';
  }
  if (js && jc) {
    const err = Math.max(...js.q.map((q, j) => Math.abs(jc.q[j] - q)));
    $('track').textContent = (err * 1000).toFixed(1);
  }
  if (S.lat.length) $('lat').textContent = median(S.lat).toFixed(1);
}

// The servos' last health readings (from `/servo_health`, about once a second).
function drawHealth() {
  const ih = at(S.hist.health, S.now);
  const h = ih >= 0 ? S.hist.health[ih] : null;
  if (!h || h === S.healthShown) return;
  S.healthShown = h;
  const f = (x, d) => (Number.isFinite(x) ? x.toFixed(d) : '-');
  const esc = (s) => String(s).replace(/[&<>"]/g, (c) => `&#${c.charCodeAt(0)};`);
  $('health').innerHTML = h.s.map((s, k) => {
    const cls = s.l >= 2 ? 'error' : s.l === 1 ? 'warn' : '';
    return `<tr class="${cls}"><td>${esc(s.n)} <small>${esc(s.hw)}</small></td>` +
      `<td id="temp${k + 1}">${f(s.t, 0)}</td><td id="volt${k + 1}">${f(s.v, 1)}</td><td>${f(s.lim, 0)}</td></tr>`;
  }).join('');
}

function median(xs) {
  const s = xs.slice().sort((a, b) => a - b);
  return s.length ? s[(s.length - 1) >> 1] : NaN;
}

function drawCamera() {
  const ii = at(S.hist.img, S.now);
  if (ii < 0) return;
  const img = S.hist.img[ii];
  $('camwrap').style.display = 'block';
  if (S.imgShown !== img) {
    $('cam').src = `data:image/${img.fmt === 'jpeg' ? 'jpeg' : 'png'};base64,${img.b64}`;
    S.imgShown = img;
  }
  const cv = $('ann'), el = $('cam');
  const cam = (S.info && S.info.camera) || { w: 1280, h: 960 };
  cv.width = el.clientWidth; cv.height = el.clientHeight;
  const ctx = cv.getContext('2d');
  const sx = cv.width / cam.w, sy = cv.height / cam.h;
  const ia = at(S.hist.ann, S.now);
  if (ia < 0) return;
  const a = S.hist.ann[ia];
  ctx.strokeStyle = '#00e676'; ctx.fillStyle = '#00e676'; ctx.lineWidth = 2; ctx.font = '11px sans-serif';
  for (const [x, y, d] of a.circles) { ctx.beginPath(); ctx.arc(x * sx, y * sy, (d / 2) * sx, 0, 2 * Math.PI); ctx.stroke(); }
  for (const pts of a.points) polyline2(ctx, pts.map(([x, y]) => [x * sx, y * sy]));
  for (const [x, y, text] of a.texts) ctx.fillText(text, x * sx, y * sy);
}
function polyline2(ctx, pts) {
  ctx.beginPath(); pts.forEach(([x, y], k) => (k ? ctx.lineTo(x, y) : ctx.moveTo(x, y))); ctx.stroke();
}

// ---------- the loop ----------
function render() {
  drawScene();
  drawPlot('plot-q', [
    { arr: S.hist.js, pick: (e) => e.q },
    { arr: S.hist.jc, pick: (e) => e.q, dash: [4, 3] },
  ], 'rad');
  drawPlot('plot-e', [{ arr: S.hist.js, pick: (e) => (e.e.length === 4 ? e.e : null) }], 'N m');
  drawNumbers();
  drawHealth();
  drawCamera();
  if (S.mode === 'replay') {
    const p = S.player;
    $('time').textContent = `${((p.cur - p.start) / 1000).toFixed(3)} s`;
    $('seek').value = String(Math.round(p.cur - p.start));
  }
  S.draws += 1;
}

function frame(ts) {
  const p = S.player;
  if (S.mode === 'replay' && p.playing) {
    if (p.last !== null) p.cur = Math.min(p.end, p.cur + (ts - p.last) * p.speed);
    p.last = ts;
    if (p.cur >= p.end) { p.playing = false; $('play').textContent = 'play'; }
    S.now = p.cur; S.dirty = true;
  }
  if (S.dirty) {
    S.dirty = false;
    render();
    const ij = at(S.hist.js, S.now);
    const js = ij >= 0 ? S.hist.js[ij] : null;
    if (S.mode === 'live' && js && js.w !== undefined && js.t !== S.lastLatT) {
      S.lastLatT = js.t;
      S.lat.push(Date.now() - js.w);
      if (S.lat.length > 5000) S.lat.splice(0, 1000);
    }
  }
  requestAnimationFrame(frame);
}

// ---------- data ----------
function reset() {
  for (const k of Object.keys(S.hist)) S.hist[k] = [];
  S.tfs = {}; S.cycles = 0; S.lat = []; S.imgShown = null; S.now = 0; S.lastLatT = -1;
  S.healthShown = null;
  $('camwrap').style.display = 'none';
}

function take(e) {
  switch (e.k) {
    case 'info':
      if (e.session !== S.session) {
        S.session = e.session; S.info = e; S.mode = e.mode; reset();
        $('mode').textContent = e.mode === 'replay' ? 'recording' : 'live run';
        if (e.mode === 'replay') loadRecording();
      }
      return;
    case 'hand': S.hand.open = !!e.open; $('mode').textContent = 'teach: drag the red tip'; break;
    case 'tfs': for (const [parent, child, p, q] of e.f) S.tfs[child] = [parent, p, q]; break;
    case 'js': S.cycles += 1; // falls through
    case 'jc': case 'tf': case 'tip': case 'ann': case 'img': case 'health': {
      const arr = S.hist[e.k];
      arr.push(e);
      if (S.mode === 'live') {
        if (e.k === 'img' && arr.length > 2) arr.shift();
        while (arr.length && arr[0].t < e.t - KEEP_MS) arr.shift();
        if (e.k === 'js' && e.t > S.now) S.now = e.t;
      }
      break;
    }
    default: return;
  }
  S.dirty = true;
}

async function loadRecording() {
  const r = await fetch('recording');
  if (!r.ok) { $('alarm').textContent = `cannot load the recording (${r.status})`; return; }
  const doc = await r.json();
  reset();
  for (const e of doc.events) take(e);
  const p = S.player;
  p.start = doc.start; p.end = doc.end; p.cur = doc.start; p.playing = false;
  $('seek').max = String(Math.round(doc.end - doc.start));
  $('player').style.display = 'flex';
  S.now = p.cur; S.dirty = true; S.ready = true;
}

function connect() {
  const es = new EventSource('events');
  es.onopen = () => { S.connected = true; showConn(); };
  es.onmessage = (m) => { try { take(JSON.parse(m.data)); } catch (err) { $('alarm').textContent = `bad event: ${err}`; } };
  es.onerror = () => {
    S.connected = false; showConn();
    if (es.readyState === EventSource.CLOSED) setTimeout(connect, 1000);
  };
}
function showConn() {
  const c = $('conn');
  c.textContent = S.connected ? 'connected' : 'offline, reconnecting';
  c.className = S.connected ? 'on' : 'off';
}

// ---------- input ----------
// The base-frame point under CSS pixel (x, y) of the 3-D view at depth `z` along the view.
function unproject(c, x, y, z) {
  const a = ((x - c.W / 2) * z) / c.focal, b = (-(y - c.H / 2) * z) / c.focal;
  return [0, 1, 2].map((i) => c.eye[i] + c.f[i] * z + c.r[i] * a + c.u[i] * b);
}
// Send the newest dragged tip position, one request at a time (the rest are superseded).
function pushHand(p) {
  const h = S.hand;
  h.next = p;
  if (h.inFlight) return;
  h.inFlight = true;
  const body = JSON.stringify({ x: p[0], y: p[1], z: p[2] });
  h.next = null;
  fetch('hand', { method: 'POST', headers: { 'X-Arm-Hand': '1', 'Content-Type': 'application/json' }, body })
    .then(async (r) => {
      if (r.ok) h.sent += 1;
      else { h.refused = await r.text(); $('alarm').textContent = h.refused; }
    })
    .catch(() => {})
    .finally(() => { h.inFlight = false; if (h.next) pushHand(h.next); });
}
function controls() {
  const cv = $('scene');
  let drag = null;
  cv.addEventListener('pointerdown', (e) => {
    cv.setPointerCapture(e.pointerId);
    const tip = S.world && S.world.stylus_tip;
    if (S.hand.open && tip) {
      const c = camera(cv.clientWidth, cv.clientHeight);
      const [x, y] = proj(c, tip[0]);
      if (Math.hypot(e.offsetX - x, e.offsetY - y) <= HANDLE_PX + 4) {
        // Drag the tip in the plane through it facing the view.
        S.hand.drag = { z: dot(sub(tip[0], c.eye), c.f), c };
        return;
      }
    }
    drag = [e.clientX, e.clientY];
  });
  cv.addEventListener('pointermove', (e) => {
    const hd = S.hand.drag;
    if (hd) { pushHand(unproject(hd.c, e.offsetX, e.offsetY, hd.z)); return; }
    if (!drag) return;
    S.view.az -= (e.clientX - drag[0]) * 0.01;
    S.view.el = Math.max(-1.5, Math.min(1.5, S.view.el + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY]; S.dirty = true;
  });
  cv.addEventListener('pointerup', () => { drag = null; S.hand.drag = null; });
  cv.addEventListener('wheel', (e) => {
    e.preventDefault();
    S.view.dist = Math.max(0.1, Math.min(5, S.view.dist * Math.exp(e.deltaY * 0.001)));
    S.dirty = true;
  }, { passive: false });
  window.addEventListener('resize', () => { S.dirty = true; });
  $('play').addEventListener('click', () => {
    const p = S.player;
    if (p.cur >= p.end) p.cur = p.start;
    p.playing = !p.playing; p.last = null;
    $('play').textContent = p.playing ? 'pause' : 'play';
  });
  $('seek').addEventListener('input', (e) => { seek(Number(e.target.value) / 1000); });
  $('speed').addEventListener('change', (e) => { S.player.speed = Number(e.target.value); });
}

// Show the recording at `sec` seconds from its start.
function seek(sec) {
  const p = S.player;
  p.cur = Math.max(p.start, Math.min(p.end, p.start + sec * 1000));
  S.now = p.cur; S.dirty = true;
}

// For tests and the curious: the state, the projection of a base-frame point (m) to CSS
// pixels of the 3-D view, seeking, and the latency figures (ms).
window.armLive = {
  S,
  project: (p) => { const cv = $('scene'); return proj(camera(cv.clientWidth, cv.clientHeight), p); },
  shown: () => S.shown,
  seek,
  latency: () => ({ n: S.lat.length, median: median(S.lat) }),
  hand: () => ({ open: S.hand.open, sent: S.hand.sent, refused: S.hand.refused }),
};

controls();
connect();
requestAnimationFrame(frame);

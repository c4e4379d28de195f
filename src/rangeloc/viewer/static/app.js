/* rangeloc viewer: plain JS + SVG, no build step, no external resources.
 *
 * Frames: the world group (#world) carries the map-to-screen transform
 * (y up, metres), so curves are drawn in metres with non-scaling strokes and
 * pan/zoom only rewrites one attribute.  Markers that must keep a screen size
 * (dots, the robot, scale bar) are re-sized from a registry on every view
 * change.  All drawing colours are SVG attributes from the shared scheme
 * (/api/style), so a serialised SVG looks like the page.
 *
 * Test hooks: every drawn locus is a <g class="locus"> in #loci-layer with
 * data-index, data-kind, data-edges and its parameters (bounded-noise regions:
 * data-kind="region", data-area, data-cells, one filled path of their cells); window.rangeloc
 * exposes the state, the request bodies, idle() and the export functions.
 */
(() => {
  'use strict';

  const SVGNS = 'http://www.w3.org/2000/svg';
  const TAU = 2 * Math.PI;
  const DEG = Math.PI / 180;
  const $ = (id) => document.getElementById(id);

  const S = {
    map: null,
    colors: null,
    mode: 'map',
    params: { d1: 1, alpha: 90, d2: 1, tx: 0, ty: 0, third: false, alpha2: 90, d3: 1, beta: 60,
      noise: false, nabs: 0.02, nrel: 0, nang: 0 }, // noise: abs in m, rel in %, angle in degrees
    view: { k: 1, cx: 0, cy: 0, W: 800, H: 600 },
    result: null, // last rangeloc-loci/1 answer drawn
    resultBody: null, // the request that produced it
    local: null, // last rangeloc-local/1 answer
    robot: { x: 0, y: 0, th: 0, valid: true },
    sim: null, // last /api/simulate answer for the robot
    selected: null, // {source: 'loci'|'local', index, param}
    error: null,
    timing: null,
    seq: 0, // bumped after every completed redraw of the loci or the local view
  };

  // ------------------------------------------------------------------ utils
  function el(name, attrs, parent) {
    const e = document.createElementNS(SVGNS, name);
    for (const [k, v] of Object.entries(attrs || {})) if (v !== undefined && v !== null) e.setAttribute(k, v);
    if (parent) parent.appendChild(e);
    return e;
  }
  function h(tag, text, cls) {
    const e = document.createElement(tag);
    if (text !== undefined) e.textContent = text;
    if (cls) e.className = cls;
    return e;
  }
  const fmt = (v, n = 3) => (Number.isFinite(v) ? (Math.abs(v) < 0.5 * 10 ** -n ? 0 : v).toFixed(n) : '–');
  const deg = (rad) => rad / DEG;
  const wrapDeg = (d) => ((d % 360) + 540) % 360 - 180;
  const wrap2pi = (t) => ((t % TAU) + TAU) % TAU;

  class ApiError extends Error {
    constructor(message, status) { super(message); this.status = status; }
  }

  async function api(path, body) {
    const opts = body === undefined ? {} : {
      method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body),
    };
    const res = await fetch(path, opts);
    let data = null;
    try { data = await res.json(); } catch (e) { data = null; }
    if (!res.ok) throw new ApiError((data && data.error) || `HTTP ${res.status}`, res.status);
    return data;
  }

  /** Run `fn` at most once at a time, `delay` ms after the last kick; kicks during a run re-run it once. */
  function liveRunner(fn, delay) {
    let timer = null, running = false, dirty = false;
    const go = async () => {
      timer = null;
      if (running) { dirty = true; return; }
      running = true; dirty = false;
      try { await fn(); } catch (e) { console.warn(e); } finally {
        running = false;
        if (dirty) go();
      }
    };
    const kick = (now) => { clearTimeout(timer); timer = setTimeout(go, now ? 0 : delay); };
    kick.idle = () => timer === null && !running && !dirty;
    return kick;
  }

  // ------------------------------------------------------------ geometry
  /** Pose position on an arc: center + cos t basis[0] + sin t basis[1]. */
  function arcPoint(c, B, t) {
    const ct = Math.cos(t), st = Math.sin(t);
    return [c[0] + ct * B[0][0] + st * B[1][0], c[1] + ct * B[0][1] + st * B[1][1]];
  }

  /** Semi-axes and axis rotation of the ellipse x = c + U e(t), U = [u v] (2x2 SVD in closed form). */
  function ellipseAxes(B) {
    const U00 = B[0][0], U10 = B[0][1], U01 = B[1][0], U11 = B[1][1];
    const E = (U00 + U11) / 2, F = (U00 - U11) / 2, G = (U10 + U01) / 2, H = (U10 - U01) / 2;
    const Q = Math.hypot(E, H), R = Math.hypot(F, G);
    const a1 = Math.atan2(G, F), a2 = Math.atan2(H, E);
    return { rx: Q + R, ry: Math.abs(Q - R), rot: (a2 + a1) / 2, det: U00 * U11 - U01 * U10 };
  }

  /** SVG path of an arc piece, exact: elliptical-arc commands in quarter turns; flat ellipses sampled. */
  function arcPathD(c, B, lo, hi) {
    const ax = ellipseAxes(B);
    const span = hi - lo;
    const p0 = arcPoint(c, B, lo);
    let d = `M${p0[0]} ${p0[1]}`;
    if (!(ax.rx > 0)) return d + `L${p0[0]} ${p0[1]}`;
    if (ax.ry < 1e-9 * ax.rx) {
      // A flat ellipse (a segment traced back and forth): SVG arcs would draw a chord.
      const n = Math.max(8, Math.ceil(span / (0.5 * DEG)));
      for (let i = 1; i <= n; i++) {
        const p = arcPoint(c, B, lo + (span * i) / n);
        d += `L${p[0]} ${p[1]}`;
      }
      return d;
    }
    const pieces = Math.max(1, Math.ceil(span / (Math.PI / 2)));
    const rotDeg = deg(ax.rot);
    const sweep = ax.det > 0 ? 1 : 0; // world frame is y-up; the transform flips it consistently
    for (let i = 1; i <= pieces; i++) {
      const p = arcPoint(c, B, lo + (span * i) / pieces);
      d += `A${ax.rx} ${ax.ry} ${rotDeg} 0 ${sweep} ${p[0]} ${p[1]}`;
    }
    return d;
  }

  /** World origins and hit points of the beams at a pose (same formula as Query.witness). */
  function witnessAt(beams, x, y, th) {
    const c = Math.cos(th), s = Math.sin(th);
    return beams.map((b) => {
      const o = [x + c * b.origin[0] - s * b.origin[1], y + s * b.origin[0] + c * b.origin[1]];
      const a = th + b.angle;
      return { origin: o, hit: [o[0] + b.reading * Math.cos(a), o[1] + b.reading * Math.sin(a)] };
    });
  }

  /** Pose on a locus at parameter `param` (theta for arcs, s in [0,1] for segments). */
  function locusPose(L, param) {
    if (L.kind === 'arc') {
      const t = param === undefined ? (L.theta[0] + L.theta[1]) / 2 : param;
      const p = arcPoint(L.center, L.basis, t);
      return [p[0], p[1], wrap2pi(t)];
    }
    if (L.kind === 'segment') {
      const s = param === undefined ? 0.5 : param;
      return [L.start[0] + s * (L.end[0] - L.start[0]), L.start[1] + s * (L.end[1] - L.start[1]), L.theta];
    }
    if (L.kind === 'region') {
      if (L.witness) return [L.witness.position[0], L.witness.position[1], L.witness.theta];
      const c = L.cells[0], n = c.polygon.length;
      const m = c.polygon.reduce((acc, q) => [acc[0] + q[0] / n, acc[1] + q[1] / n], [0, 0]);
      return [m[0], m[1], (c.theta[0] + c.theta[1]) / 2];
    }
    return [L.position[0], L.position[1], L.theta];
  }

  /** Parameter of the locus point nearest to world point q. */
  function nearestParam(L, q) {
    if (L.kind === 'segment') {
      const dx = L.end[0] - L.start[0], dy = L.end[1] - L.start[1];
      const l2 = dx * dx + dy * dy;
      return l2 > 0 ? Math.min(1, Math.max(0, ((q[0] - L.start[0]) * dx + (q[1] - L.start[1]) * dy) / l2)) : 0.5;
    }
    if (L.kind !== 'arc') return undefined;
    const [lo, hi] = L.theta;
    const dist = (t) => { const p = arcPoint(L.center, L.basis, t); return (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2; };
    const n = 256;
    let best = lo, bestD = Infinity;
    for (let i = 0; i <= n; i++) {
      const t = lo + ((hi - lo) * i) / n, dd = dist(t);
      if (dd < bestD) { bestD = dd; best = t; }
    }
    // Refine by golden-section search in the neighbouring cells.
    let a = Math.max(lo, best - (hi - lo) / n), b = Math.min(hi, best + (hi - lo) / n);
    for (let it = 0; it < 30; it++) {
      const m1 = b - 0.618 * (b - a), m2 = a + 0.618 * (b - a);
      if (dist(m1) < dist(m2)) b = m2; else a = m1;
    }
    return (a + b) / 2;
  }

  // ------------------------------------------------------------ view
  const svg = $('view');
  const world = $('world');
  const sized = { loci: [], witness: [], robot: [], local: [] }; // screen-size updaters per layer

  function px(n) { return n / S.view.k; }

  function applyView() {
    const v = S.view;
    const tx = v.W / 2 - v.k * v.cx, ty = v.H / 2 + v.k * v.cy;
    world.setAttribute('transform', `matrix(${v.k} 0 0 ${-v.k} ${tx} ${ty})`);
    for (const list of Object.values(sized)) for (const f of list) f();
    drawScaleBar();
  }

  function toWorld(clientX, clientY) {
    const r = svg.getBoundingClientRect(), v = S.view;
    return [v.cx + (clientX - r.left - v.W / 2) / v.k, v.cy - (clientY - r.top - v.H / 2) / v.k];
  }

  function measure() {
    const r = svg.getBoundingClientRect();
    S.view.W = Math.max(1, r.width);
    S.view.H = Math.max(1, r.height);
  }

  function fitTo(x0, y0, x1, y1) {
    measure();
    const w = Math.max(x1 - x0, 1e-9), hgt = Math.max(y1 - y0, 1e-9);
    S.view.k = 0.9 * Math.min(S.view.W / w, S.view.H / hgt);
    S.view.cx = (x0 + x1) / 2;
    S.view.cy = (y0 + y1) / 2;
    applyView();
  }

  function fit() {
    if (S.mode === 'local') return fitLocal();
    const [x0, y0, x1, y1] = S.map.bounds;
    fitTo(x0, y0, x1, y1);
  }

  function zoomAt(factor, clientX, clientY) {
    const before = toWorld(clientX, clientY);
    S.view.k = Math.min(1e7, Math.max(1e-4, S.view.k * factor));
    const after = toWorld(clientX, clientY);
    S.view.cx += before[0] - after[0];
    S.view.cy += before[1] - after[1];
    applyView();
  }

  function niceLength(target) {
    const p = 10 ** Math.floor(Math.log10(target));
    for (const m of [1, 2, 5, 10]) if (m * p >= target) return m * p;
    return 10 * p;
  }

  function drawScaleBar() {
    const g = $('overlay');
    g.replaceChildren();
    const len = niceLength(90 / S.view.k);
    const w = len * S.view.k, x = 16, y = S.view.H - 18;
    const ink = '#39414f';
    el('path', { d: `M${x} ${y - 5}V${y}H${x + w}V${y - 5}`, fill: 'none', stroke: ink, 'stroke-width': 1.5 }, g);
    const t = el('text', { x: x + w / 2, y: y - 8, 'text-anchor': 'middle', 'font-size': 12, fill: ink,
      'font-family': 'system-ui, sans-serif' }, g);
    t.textContent = len >= 1 ? `${len} m` : `${+(len * 100).toPrecision(3)} cm`;
  }

  // ------------------------------------------------------------ map
  function drawMap() {
    const C = S.colors;
    const gj = S.map.geojson;
    const polys = gj.type === 'Polygon' ? [gj.coordinates] : gj.coordinates;
    let d = '';
    for (const poly of polys) for (const ring of poly) {
      d += 'M' + ring.map((p) => `${p[0]} ${p[1]}`).join('L') + 'Z';
    }
    const free = $('free');
    free.setAttribute('d', d);
    free.setAttribute('fill', C.free);
    free.setAttribute('fill-rule', 'evenodd');
    free.setAttribute('stroke', 'none');
    const edges = $('edges');
    edges.replaceChildren();
    S.map.segments.forEach((s, k) => {
      el('line', { x1: s[0], y1: s[1], x2: s[2], y2: s[3], stroke: C.wall, 'stroke-width': 2,
        'stroke-linecap': 'round', 'vector-effect': 'non-scaling-stroke', 'data-edge': k }, edges);
    });
    $('background').setAttribute('fill', '#ffffff');
  }

  function highlightEdges(list) {
    const set = new Set(list || []);
    for (const line of $('edges').children) {
      const on = set.has(+line.dataset.edge);
      line.setAttribute('stroke-width', on ? 4.5 : 2);
    }
  }

  // ------------------------------------------------------------ params
  const PARAMS = ['d1', 'alpha', 'd2', 'tx', 'ty', 'alpha2', 'd3', 'beta', 'nabs', 'nrel', 'nang'];
  const NOISE_PARAMS = ['nabs', 'nrel', 'nang'];
  const DIGITS = { d1: 4, d2: 4, d3: 4, tx: 4, ty: 4, alpha: 2, alpha2: 2, beta: 2, nabs: 4, nrel: 2, nang: 2 };

  function setupParams() {
    const sc = S.map.scale;
    const dStep = +(sc / 2000).toPrecision(2);
    const ranges = {
      d1: [dStep, sc, dStep], d2: [dStep, sc, dStep], d3: [dStep, sc, dStep],
      tx: [-sc / 4, sc / 4, dStep], ty: [-sc / 4, sc / 4, dStep],
      alpha: [-180, 180, 0.1], alpha2: [-180, 180, 0.1], beta: [1, 179, 0.1],
      nabs: [0, +(sc / 20).toPrecision(2), dStep / 10], nrel: [0, 10, 0.1], nang: [0, 5, 0.05],
    };
    for (const name of PARAMS) {
      const [lo, hi, step] = ranges[name];
      const range = $(name), num = $(`${name}-num`);
      range.min = lo; range.max = hi; range.step = step;
      num.step = 'any';
      if (name.startsWith('d')) { num.min = 0; num.max = S.map.limits.max_reading; }
      if (NOISE_PARAMS.includes(name)) { num.min = 0; if (name !== 'nabs') num.max = ranges[name][1]; }
      range.addEventListener('input', () => setParam(name, +range.value, 'range', true));
      num.addEventListener('input', () => {
        const v = num.valueAsNumber;
        if (Number.isFinite(v) && num.checkValidity()) setParam(name, v, 'num', true);
      });
    }
    $('third').addEventListener('change', () => {
      S.params.third = $('third').checked;
      $('third-box').hidden = !S.params.third;
      onRigChange();
    });
    $('noise').addEventListener('change', () => {
      S.params.noise = $('noise').checked;
      $('noise-box').hidden = !S.params.noise;
      if (S.mode !== 'local') queryRun();
    });
    $('follow').addEventListener('change', () => {
      if ($('follow').checked) simRun(true);
    });
    for (const name of PARAMS) showParam(name);
  }

  function showParam(name, skip) {
    const v = S.params[name];
    if (skip !== 'range') $(name).value = v;
    if (skip !== 'num') $(`${name}-num`).value = +v.toFixed(DIGITS[name]);
  }

  /** A parameter changed (by the user when `user`). */
  function setParam(name, value, from, user) {
    S.params[name] = value;
    showParam(name, from);
    if (name === 'beta') { localRun(); return; }
    // The bounds change the answer only, not the robot's readings.
    if (NOISE_PARAMS.includes(name)) { if (S.mode !== 'local' && S.params.noise) queryRun(); return; }
    if (user && /^d\d$/.test(name) && $('follow').checked) {
      // The user now sets the readings: the robot keeps its pose but stops driving them.
      $('follow').checked = false;
    }
    // The map's queries wait while the local view is shown (setMode refreshes them).
    if (S.mode === 'local') { localRun(); return; }
    if (/^d\d$/.test(name)) { queryRun(); updateRobotCheck(); return; }
    onRigChange();
  }

  function onRigChange(now) {
    if (S.mode === 'local') { localRun(now); return; }
    if ($('follow').checked) simRun(now); else { queryRun(now); simRun(now); }
  }

  function rigFields() {
    const p = S.params;
    const f = { alpha: p.alpha };
    if (p.tx !== 0 || p.ty !== 0) f.t = [p.tx, p.ty];
    if (p.third) f.alpha2 = p.alpha2;
    return f;
  }

  function locateBody() {
    const p = S.params;
    const b = { ...rigFields(), d1: p.d1, d2: p.d2 };
    if (p.third) b.d3 = p.d3;
    if (p.noise) b.noise = { abs: p.nabs, rel: p.nrel / 100, angle_deg: p.nang };
    return b;
  }

  function localBody() {
    const p = S.params;
    const b = { d1: p.d1, alpha: p.alpha, d2: p.d2, wall_angle_deg: p.beta };
    if (p.tx !== 0 || p.ty !== 0) b.t = [p.tx, p.ty];
    return b;
  }

  // ------------------------------------------------------------ status
  function setStatus(text, isError) {
    const st = $('status');
    st.textContent = text;
    st.classList.toggle('error', !!isError);
    st.title = text;
  }

  function showTiming() {
    if (S.error) { setStatus(S.error, true); return; }
    const t = S.timing;
    if (!t) return;
    const solver = t.solverMs === null ? '' : ` (solver ${t.solverMs.toFixed(1)} ms)`;
    setStatus(`${t.what} · ${t.roundMs.toFixed(0)} ms${solver}`);
    $('status').dataset.ms = t.roundMs.toFixed(1);
  }

  // ------------------------------------------------------------ loci
  async function doLocate() {
    const body = locateBody();
    const t0 = performance.now();
    try {
      const res = await api('/api/locate', body);
      const roundMs = performance.now() - t0;
      S.result = res; S.resultBody = body; S.error = null;
      const n = res.loci.length;
      const what = res.query.noise ? `${n} ${n === 1 ? 'region' : 'regions'}` : `${n} ${n === 1 ? 'locus' : 'loci'}`;
      S.timing = { what, roundMs, solverMs: 1000 * res.stats.seconds };
      if (S.selected && S.selected.source === 'loci') S.selected = null;
      drawLoci();
    } catch (e) {
      S.error = e.message; S.result = null; S.resultBody = body;
      drawLoci();
    }
    showTiming();
    updateRobotCheck();
    S.seq += 1;
    document.body.dataset.seq = S.seq;
  }

  function lineAttrs(color, width, extra) {
    return { fill: 'none', stroke: color, 'stroke-width': width, 'stroke-linecap': 'round', 'stroke-linejoin': 'round',
      'vector-effect': 'non-scaling-stroke', ...(extra || {}) };
  }

  function drawLoci() {
    const layer = $('loci-layer');
    layer.replaceChildren();
    sized.loci = [];
    const C = S.colors;
    const loci = S.result ? S.result.loci : [];
    layer.dataset.count = loci.length;
    loci.forEach((L, i) => {
      const g = el('g', { class: 'locus', 'data-index': i, 'data-kind': L.kind, 'data-edges': L.edges.join(',') }, layer);
      let d;
      if (L.kind === 'region') { drawRegion(g, L); return; }
      if (L.kind === 'arc') {
        g.dataset.thetaLo = L.theta[0]; g.dataset.thetaHi = L.theta[1];
        d = arcPathD(L.center, L.basis, L.theta[0], L.theta[1]);
      } else if (L.kind === 'segment') {
        g.dataset.theta = L.theta;
        d = `M${L.start[0]} ${L.start[1]}L${L.end[0]} ${L.end[1]}`;
      }
      if (d !== undefined) {
        el('path', { d, class: 'curve', ...lineAttrs(C.locus, 2.5) }, g);
        el('path', { d, class: 'hit', ...lineAttrs('#000', 14, { 'stroke-opacity': 0, 'pointer-events': 'stroke' }) }, g);
      } else {
        g.dataset.theta = L.theta;
        const [x, y] = L.position;
        const tick = el('line', lineAttrs(C.point, 2), g);
        const dot = el('circle', { cx: x, cy: y, fill: C.point, stroke: '#fff', 'stroke-width': 1.5,
          'vector-effect': 'non-scaling-stroke', class: 'curve' }, g);
        const hit = el('circle', { cx: x, cy: y, fill: '#000', 'fill-opacity': 0, class: 'hit' }, g);
        const f = () => {
          dot.setAttribute('r', px(5)); hit.setAttribute('r', px(10));
          tick.setAttribute('x1', x); tick.setAttribute('y1', y);
          tick.setAttribute('x2', x + px(16) * Math.cos(L.theta)); tick.setAttribute('y2', y + px(16) * Math.sin(L.theta));
        };
        f();
        sized.loci.push(f);
      }
    });
    if (!S.selected || S.selected.source !== 'loci') { clearWitness(); showInfo(null); }
  }

  function setLocusEmphasis(index, on) {
    const g = $('loci-layer').querySelector(`g.locus[data-index="${index}"] .curve`);
    if (!g || g.tagName !== 'path') return;
    if (g.dataset.region) g.setAttribute('fill-opacity', on ? 0.65 : 0.35);
    else g.setAttribute('stroke-width', on ? 4.5 : 2.5);
  }

  // ------------------------------------------------------------ regions (bounded noise)
  /** A region: its cells' polygons as one path, filled (nonzero: counter-clockwise cells fill their union evenly). */
  function drawRegion(g, L) {
    const C = S.colors;
    g.dataset.thetaLo = L.theta[0]; g.dataset.thetaHi = L.theta[1];
    g.dataset.area = L.area; g.dataset.cells = L.cells.length;
    const d = L.cells.map((c) => 'M' + c.polygon.map((q) => `${q[0]} ${q[1]}`).join('L') + 'Z').join('');
    // No outline: the cells' own edges would stripe the union.
    el('path', { d, class: 'curve hit', 'data-region': 1, fill: C.locus, 'fill-opacity': 0.35, 'fill-rule': 'nonzero',
      stroke: 'none', 'pointer-events': 'all' }, g);
  }

  /** Is (x, y) inside the polygon (crossing number)? */
  function inPolygon(poly, x, y) {
    let inside = false;
    for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
      const [xi, yi] = poly[i], [xj, yj] = poly[j];
      if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) inside = !inside;
    }
    return inside;
  }

  /** Does a cell of region L hold pose (x, y, th): heading in its slice, position in its polygon? */
  function inRegion(L, x, y, th) {
    return L.cells.some((c) => c.theta[0] + wrap2pi(th - c.theta[0]) <= c.theta[1] + 1e-9 && inPolygon(c.polygon, x, y));
  }

  /** An area in m² or, below a square decimetre, cm². */
  const areaText = (a) => (a < 0.01 ? `${fmt(a * 1e4, 2)} cm²` : `${fmt(a, 4)} m²`);

  // ------------------------------------------------------------ witness
  function clearWitness() {
    $('witness-layer').replaceChildren();
    sized.witness = [];
  }

  /** Draw a witness: sensor(s), rays and hit points, heading arrow. */
  function drawWitness(pose, beams, hits) {
    clearWitness();
    const layer = $('witness-layer');
    const C = S.colors;
    const [x, y, th] = pose;
    // (A region's witness reads within the bounds, not the nominal readings: its own hits.)
    const w = hits || witnessAt(beams, x, y, th);
    for (const b of w) {
      el('line', { x1: b.origin[0], y1: b.origin[1], x2: b.hit[0], y2: b.hit[1], ...lineAttrs(C.witness, 2) }, layer);
    }
    const dots = [];
    for (const b of w) {
      dots.push([el('circle', { cx: b.hit[0], cy: b.hit[1], fill: C.witness, stroke: '#fff', 'stroke-width': 1,
        'vector-effect': 'non-scaling-stroke' }, layer), 4]);
    }
    const seen = new Set();
    for (const b of w) {
      const key = b.origin.map((v) => v.toFixed(9)).join();
      if (seen.has(key)) continue;
      seen.add(key);
      dots.push([el('circle', { cx: b.origin[0], cy: b.origin[1], fill: '#fff', stroke: C.witness, 'stroke-width': 2.5,
        'vector-effect': 'non-scaling-stroke', class: 'sensor' }, layer), 5]);
    }
    const f = () => { for (const [c, r] of dots) c.setAttribute('r', px(r)); };
    f();
    sized.witness.push(f);
    return w;
  }

  function showInfo(info) {
    const box = $('info');
    box.replaceChildren();
    if (!info) {
      box.appendChild(h('p', S.mode === 'local' ? 'Hover an ellipse to see a pose on it.'
        : 'Hover or click a locus to see its witness.', 'hint'));
      return;
    }
    const table = h('table');
    for (const [k, v, cls] of info) {
      const tr = h('tr');
      tr.appendChild(h('td', k));
      tr.appendChild(h('td', v, cls));
      table.appendChild(tr);
    }
    box.appendChild(table);
  }

  const ptText = (p) => `(${fmt(p[0])}, ${fmt(p[1])})`;

  /** "lo° → hi° (+span°)" with both ends in [0°, 360°): the solver's hi may pass 2π. */
  function thetaRange([lo, hi], digits) {
    const a = deg(lo), b = deg(hi);
    return `${fmt(a, digits)}° → ${fmt(b % 360, digits)}° (+${fmt(b - a, digits)}°)`;
  }

  function regionInfo(L, index) {
    const beams = S.result.query.beams;
    const pose = locusPose(L);
    const rows = [['region', `#${index} · ${L.cells.length} cells`, 'kind'], ['edges', L.edges.join(', ')],
      ['θ range', thetaRange(L.theta, 2)], ['area', areaText(L.area)]];
    if (L.pose) {
      const [lo, hi] = L.bbox;
      rows.push(['fit', `${ptText(L.pose)} at ${fmt(deg(L.pose[2]), 2)}°`],
        ['give or take', `±${fmt(50 * (hi[0] - lo[0]), 1)} × ±${fmt(50 * (hi[1] - lo[1]), 1)} cm, ±${fmt(deg(hi[2] - lo[2]) / 2, 2)}°`]);
    }
    if (!L.witness) {
      rows.push(['witness', 'none found (kept: no part of it is proven infeasible)']);
      return { rows, pose, beams: [] };
    }
    rows.push(['witness', `${ptText(pose)} at ${fmt(deg(pose[2]), 2)}°`]);
    const w = L.witness.hits.map((hit, k) => ({ origin: L.witness.origins ? L.witness.origins[k] : [pose[0], pose[1]], hit }));
    w.forEach((b, k) => rows.push([`hit ${k + 1}`, `${ptText(b.hit)} reads ${fmt(L.witness.readings[k], 4)} m`]));
    return { rows, pose, beams, hits: w };
  }

  function locusInfo(L, index, param) {
    if (L.kind === 'region') return regionInfo(L, index);
    const pose = locusPose(L, param);
    const beams = S.result.query.beams;
    const w = witnessAt(beams, pose[0], pose[1], pose[2]);
    const rows = [['locus', `#${index} · ${L.kind}`, 'kind'], ['edges', L.edges.join(', ')]];
    if (L.kind === 'arc') rows.push(['θ range', thetaRange(L.theta, 2)]);
    else rows.push(['θ', `${fmt(deg(L.theta), 2)}°`]);
    if (L.kind === 'segment') rows.push(['from', ptText(L.start)], ['to', ptText(L.end)]);
    rows.push(['pose', `${ptText(pose)} at ${fmt(deg(pose[2]), 2)}°`]);
    w.forEach((b, k) => rows.push([`hit ${k + 1}`, `${ptText(b.hit)} on edge ${L.edges[k]}`]));
    return { rows, pose, beams };
  }

  function showLocus(index, param, pinned) {
    const L = S.result && S.result.loci[index];
    if (!L) return;
    const { rows, pose, beams, hits } = locusInfo(L, index, param);
    drawWitness(pose, beams, hits);
    showInfo(rows);
    highlightEdges(L.edges);
    $('from-locus').disabled = !(S.selected && S.selected.source === 'loci' && L.edges.length >= 2);
    if (pinned) $('info').dataset.index = index;
  }

  function selectLocus(index, param) {
    if (S.selected && S.selected.source === 'loci') setLocusEmphasis(S.selected.index, false);
    S.selected = index === null ? null : { source: 'loci', index, param };
    if (index === null) {
      clearWitness(); showInfo(null); highlightEdges([]); $('from-locus').disabled = true;
      delete $('info').dataset.index;
      return;
    }
    setLocusEmphasis(index, true);
    showLocus(index, param, true);
  }

  // ------------------------------------------------------------ tooltip / hover
  const tip = $('tooltip');
  function showTip(clientX, clientY, lines) {
    tip.replaceChildren(...lines.map((l) => h('div', l)));
    tip.hidden = false;
    const r = $('stage').getBoundingClientRect();
    let x = clientX - r.left + 14, y = clientY - r.top + 14;
    if (x + tip.offsetWidth > r.width - 8) x = clientX - r.left - tip.offsetWidth - 14;
    if (y + tip.offsetHeight > r.height - 8) y = clientY - r.top - tip.offsetHeight - 14;
    tip.style.left = `${x}px`; tip.style.top = `${y}px`;
  }
  function hideTip() { tip.hidden = true; }

  let hoverIndex = null;
  function onLocusHover(ev, g) {
    const index = +g.dataset.index;
    const L = S.result.loci[index];
    const q = toWorld(ev.clientX, ev.clientY);
    const param = nearestParam(L, q);
    if (hoverIndex !== index) {
      if (hoverIndex !== null && !(S.selected && S.selected.index === hoverIndex)) setLocusEmphasis(hoverIndex, false);
      hoverIndex = index;
      setLocusEmphasis(index, true);
    }
    showLocus(index, param, false);
    const pose = locusPose(L, param);
    const range = L.kind === 'arc' || L.kind === 'region' ? `θ ${thetaRange(L.theta, 1)}` : `θ = ${fmt(deg(L.theta), 1)}°`;
    const last = L.kind === 'region' ? `area ${areaText(L.area)}, ${L.cells.length} cells` : `pose ${ptText(pose)}, ${fmt(deg(pose[2]), 1)}°`;
    showTip(ev.clientX, ev.clientY, [`${L.kind} #${index} · edges ${L.edges.join(', ')}`, range, last]);
  }
  function onLocusLeave() {
    hideTip();
    if (hoverIndex !== null && !(S.selected && S.selected.source === 'loci' && S.selected.index === hoverIndex)) {
      setLocusEmphasis(hoverIndex, false);
    }
    hoverIndex = null;
    if (S.selected && S.selected.source === 'loci') showLocus(S.selected.index, S.selected.param, true);
    else if (S.selected && S.selected.source === 'local') showLocal(S.selected.index, S.selected.param);
    else { clearWitness(); showInfo(null); highlightEdges([]); }
  }

  // ------------------------------------------------------------ robot
  async function doSimulate() {
    const r = S.robot;
    const body = { ...rigFields(), pose: [r.x, r.y, deg(r.th)] };
    try {
      S.sim = await api('/api/simulate', body);
      r.valid = true;
      if ($('follow').checked) {
        const [d1, d2, d3] = S.sim.readings;
        S.params.d1 = d1; S.params.d2 = d2; showParam('d1'); showParam('d2');
        if (S.params.third) { S.params.d3 = d3; showParam('d3'); }
      }
      S.robotError = null;
    } catch (e) {
      S.sim = null; r.valid = false;
      S.robotError = e.message;
    }
    drawRobot();
    if ($('follow').checked && r.valid) await doLocate();
    else updateRobotCheck();
    if (S.robotError) setStatus(`robot: ${S.robotError}`, true);
  }

  function drawRobot() {
    const rays = $('robot-rays'), layer = $('robot-layer');
    rays.replaceChildren(); layer.replaceChildren();
    sized.robot = [];
    const C = S.colors, r = S.robot;
    const g = el('g', { id: 'robot', 'data-x': r.x, 'data-y': r.y, 'data-theta-deg': deg(r.th), 'data-valid': r.valid }, layer);
    const dots = [];
    if (S.sim) {
      for (const ray of S.sim.rays) {
        el('line', { x1: ray.origin[0], y1: ray.origin[1], x2: ray.hit[0], y2: ray.hit[1],
          ...lineAttrs(C.truth, 1.5, { 'stroke-dasharray': '5 4', 'stroke-opacity': 0.85 }) }, rays);
        dots.push([el('circle', { cx: ray.hit[0], cy: ray.hit[1], fill: C.truth, 'fill-opacity': 0.85 }, rays), 3.5]);
      }
    }
    const stem = el('line', lineAttrs(C.truth, 2.5), g);
    const handle = el('circle', { class: 'robot-handle', id: 'robot-handle', fill: '#fff', stroke: C.truth,
      'stroke-width': 2.5, 'vector-effect': 'non-scaling-stroke' }, g);
    const body = el('circle', { class: 'robot-body', id: 'robot-body', cx: r.x, cy: r.y,
      fill: r.valid ? C.truth : '#9a9aa6', stroke: r.valid ? '#fff' : '#b3261e', 'stroke-width': 2.5,
      'vector-effect': 'non-scaling-stroke' }, g);
    const f = () => {
      const L = px(34);
      const hx = r.x + L * Math.cos(r.th), hy = r.y + L * Math.sin(r.th);
      stem.setAttribute('x1', r.x); stem.setAttribute('y1', r.y);
      stem.setAttribute('x2', hx); stem.setAttribute('y2', hy);
      handle.setAttribute('cx', hx); handle.setAttribute('cy', hy); handle.setAttribute('r', px(6));
      body.setAttribute('r', px(9));
      for (const [c, rr] of dots) c.setAttribute('r', px(rr));
    };
    f();
    sized.robot.push(f);
    $('robot-pose').textContent = `(${fmt(r.x)}, ${fmt(r.y)}) at ${fmt(wrapDeg(deg(r.th)), 1)}°`;
    const rd = $('robot-readings');
    if (S.sim) {
      rd.textContent = S.sim.readings.map((v) => fmt(v, 4)).join(' · ') + ' m';
      rd.title = S.sim.readings.map((v, k) => `d${k + 1} = ${v}`).join('\n');
      rd.dataset.values = JSON.stringify(S.sim.readings);
    } else {
      rd.textContent = S.robotError || '–';
      delete rd.dataset.values;
    }
  }

  /** Does the robot's pose lie on one of the drawn loci (and do the readings match)? */
  function robotOnLocus() {
    if (!S.result || !S.sim) return null;
    const r = S.robot, tolP = 1e-6 * S.map.scale + 1e-9, th = wrap2pi(r.th);
    const same = S.sim.readings.length === S.result.query.beams.length &&
      S.sim.readings.every((v, k) => Math.abs(v - S.result.query.beams[k].reading) <= 1e-9 * S.map.scale);
    if (!same) return { match: false, why: 'readings changed' };
    for (let i = 0; i < S.result.loci.length; i++) {
      const L = S.result.loci[i];
      if (L.kind === 'region') {
        if (inRegion(L, r.x, r.y, th)) return { match: true, index: i, kind: 'region' };
        continue;
      }
      let pose = null;
      if (L.kind === 'arc') {
        let t = L.theta[0] + wrap2pi(th - L.theta[0]);
        if (t > L.theta[1] + 1e-9) continue;
        pose = arcPoint(L.center, L.basis, t);
      } else {
        if (Math.abs(Math.sin((th - L.theta) / 2)) > 1e-7) continue;
        pose = L.kind === 'point' ? L.position : (() => {
          const s = nearestParam(L, [r.x, r.y]);
          return locusPose(L, s);
        })();
      }
      if (Math.hypot(pose[0] - r.x, pose[1] - r.y) <= tolP) return { match: true, index: i };
    }
    return { match: false, why: S.result.query.noise ? 'in no region' : 'not on any locus' };
  }

  function updateRobotCheck() {
    const out = $('robot-check');
    const res = robotOnLocus();
    out.className = '';
    if (!res) { out.textContent = '–'; delete out.dataset.index; return; }
    if (res.match) {
      out.textContent = `yes: ${res.kind || 'locus'} #${res.index}`;
      out.className = 'ok';
      out.dataset.index = res.index;
    } else {
      out.textContent = `no: ${res.why}`;
      out.className = 'bad';
      delete out.dataset.index;
    }
  }

  // ------------------------------------------------------------ local view
  async function doLocal() {
    if (S.mode !== 'local') return;
    const body = localBody();
    const t0 = performance.now();
    try {
      S.local = await api('/api/local', body);
      S.error = null;
      const roundMs = performance.now() - t0;
      S.timing = { what: 'two-wall quartic: 2 ellipses', roundMs, solverMs: null };
      $('m2').textContent = S.local.m2 === null ? '∞ (vertical)' : fmt(S.local.m2, 4);
      const eqs = S.local.ellipses.map((E) => E.equation).filter(Boolean);
      $('quartic').textContent = eqs.length === 2 ? `(${eqs[0].replace(' = 0', '')}) · (${eqs[1].replace(' = 0', '')}) = 0` : '';
    } catch (e) {
      S.local = null; S.error = e.message;
    }
    drawLocal();
    if (!S.localFitted && S.local) { fitLocal(); S.localFitted = true; }
    showTiming();
    S.seq += 1;
    document.body.dataset.seq = S.seq;
  }

  function localExtent() {
    let x0 = -1e-3, y0 = -1e-3, x1 = 1e-3, y1 = 1e-3;
    for (const E of (S.local ? S.local.ellipses : [])) {
      for (let i = 0; i < 64; i++) {
        const p = arcPoint(E.center, E.basis, (TAU * i) / 64);
        x0 = Math.min(x0, p[0]); y0 = Math.min(y0, p[1]); x1 = Math.max(x1, p[0]); y1 = Math.max(y1, p[1]);
      }
    }
    return [x0, y0, x1, y1];
  }

  function fitLocal() {
    const [x0, y0, x1, y1] = localExtent();
    const m = 0.08 * Math.max(x1 - x0, y1 - y0);
    fitTo(x0 - m, y0 - m, x1 + m, y1 + m);
  }

  function drawLocal() {
    const layer = $('local-layer');
    layer.replaceChildren();
    sized.local = [];
    if (!S.local) return;
    const C = S.colors;
    const [x0, y0, x1, y1] = localExtent();
    const R = 50 * Math.max(x1 - x0, y1 - y0, 1);
    const labels = [];
    for (const w of S.local.walls) {
      const [dx, dy] = w.direction;
      el('line', { x1: -R * dx, y1: -R * dy, x2: R * dx, y2: R * dy, class: 'wall', 'data-wall': w.name,
        ...lineAttrs(C.wall, 2.5) }, layer);
      const t = el('text', { 'font-size': 1, fill: C.wall, 'font-weight': 600, 'font-family': 'system-ui, sans-serif' }, layer);
      t.textContent = w.name;
      labels.push([t, w.direction]);
    }
    S.local.ellipses.forEach((E, i) => {
      const d = arcPathD(E.center, E.basis, 0, TAU);
      const dashed = E.sense === 'mirror';
      const color = dashed ? C.mirror : C.locus;
      const g = el('g', { class: 'ellipse-group', 'data-index': i, 'data-sense': E.sense }, layer);
      const p = el('path', { d, class: 'ellipse', 'data-sense': E.sense,
        ...lineAttrs(color, 2.5, dashed ? { 'stroke-dasharray': '9 7', 'stroke-opacity': 0.9 } : {}) }, g);
      el('path', { d, class: 'hit', ...lineAttrs('#000', 14, { 'stroke-opacity': 0, 'pointer-events': 'stroke' }) }, g);
      p.dataset.center = JSON.stringify(E.center);
    });
    const origin = el('circle', { cx: 0, cy: 0, fill: C.wall }, layer);
    const f = () => {
      origin.setAttribute('r', px(3.5));
      // Text in the y-up world would be mirrored: flip it back locally.
      // Labels at a fixed screen distance from the corner, inside the view.
      const L = px(0.42 * Math.min(S.view.W, S.view.H));
      for (const [t, [dx, dy]] of labels) {
        const x = L * dx + px(8), y = L * dy - px(18);
        t.setAttribute('transform', `translate(${x} ${y}) scale(${px(14)} ${-px(14)})`);
      }
    };
    f();
    sized.local.push(f);
    if (S.selected && S.selected.source === 'local') showLocal(S.selected.index, S.selected.param);
  }

  function showLocal(index, param) {
    const E = S.local && S.local.ellipses[index];
    if (!E) return;
    const t = param === undefined ? Math.PI / 4 : param;
    const p = arcPoint(E.center, E.basis, t);
    const w = drawWitness([p[0], p[1], t], E.beams);
    showInfo([
      ['ellipse', E.sense === 'actual' ? 'actual sense (+α), solid' : 'mirrored sense (−α), dashed', 'kind'],
      ['pose', `${ptText(p)} at ${fmt(wrapDeg(deg(t)), 2)}°`],
      ...w.map((b, k) => [`hit ${k + 1}`, `${ptText(b.hit)} on L${k + 1}`]),
      ['conic', E.equation || E.conic.map((c) => fmt(c, 3)).join(', ')],
    ]);
  }

  function onEllipseHover(ev, g) {
    const index = +g.dataset.index;
    const E = S.local.ellipses[index];
    const q = toWorld(ev.clientX, ev.clientY);
    const t = nearestParam({ kind: 'arc', theta: [0, TAU], center: E.center, basis: E.basis }, q);
    showLocal(index, t);
    showTip(ev.clientX, ev.clientY, [E.sense === 'actual' ? 'actual rotation sense (+α)' : 'mirrored sense (−α)',
      `θ = ${fmt(wrapDeg(deg(t)), 1)}°`]);
    return t;
  }

  function setMode(mode) {
    if (mode === S.mode) return;
    S.mode = mode;
    document.body.dataset.view = mode;
    $('tab-map').setAttribute('aria-pressed', mode === 'map');
    $('tab-local').setAttribute('aria-pressed', mode === 'local');
    const show = (id, on) => $(id).setAttribute('display', on ? 'inline' : 'none');
    show('map-layer', mode === 'map'); show('loci-layer', mode === 'map');
    show('robot-layer', mode === 'map'); show('robot-rays', mode === 'map');
    show('local-layer', mode === 'local');
    hideTip();
    if (S.selected && S.selected.source === 'local') S.selected = null;
    clearWitness(); showInfo(null);
    S.error = null;
    if (mode === 'local') { S.localFitted = false; localRun(true); } else {
      fit();
      onRigChange(true); // readings or the rig may have changed in the local view
    }
  }

  /** Angle of L2 from L1 for the walls of a locus: edge j's line direction relative to edge i's. */
  function wallAngleOf(L) {
    const [i, j] = L.edges;
    const a = S.map.segments[i], b = S.map.segments[j];
    const ai = Math.atan2(a[3] - a[1], a[2] - a[0]), aj = Math.atan2(b[3] - b[1], b[2] - b[0]);
    let d = deg(aj - ai) % 180;
    if (d < 0) d += 180;
    return Math.min(179, Math.max(1, d));
  }

  // ------------------------------------------------------------ pointer input
  let drag = null;
  svg.addEventListener('pointerdown', (ev) => {
    if (ev.button !== 0) return;
    const target = ev.target;
    const q = toWorld(ev.clientX, ev.clientY);
    if (target.classList.contains('robot-body')) {
      drag = { kind: 'robot', dx: S.robot.x - q[0], dy: S.robot.y - q[1] };
    } else if (target.classList.contains('robot-handle')) {
      drag = { kind: 'turn' };
    } else {
      drag = { kind: 'pan', x: ev.clientX, y: ev.clientY, cx: S.view.cx, cy: S.view.cy, moved: false, target };
      svg.classList.add('panning');
    }
    svg.setPointerCapture(ev.pointerId);
    ev.preventDefault();
  });

  svg.addEventListener('pointermove', (ev) => {
    const q = toWorld(ev.clientX, ev.clientY);
    $('cursor').textContent = `x ${fmt(q[0])}  y ${fmt(q[1])}`;
    if (!drag) return;
    if (drag.kind === 'robot') {
      S.robot.x = q[0] + drag.dx; S.robot.y = q[1] + drag.dy;
      drawRobot(); simRun();
    } else if (drag.kind === 'turn') {
      S.robot.th = wrap2pi(Math.atan2(q[1] - S.robot.y, q[0] - S.robot.x));
      drawRobot(); simRun();
    } else if (drag.kind === 'pan') {
      const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
      if (Math.abs(dx) + Math.abs(dy) > 3) drag.moved = true;
      if (drag.moved) {
        S.view.cx = drag.cx - dx / S.view.k; S.view.cy = drag.cy + dy / S.view.k;
        applyView();
      }
    }
  });

  function endDrag(ev) {
    if (!drag) return;
    const d = drag;
    drag = null;
    svg.classList.remove('panning');
    if (d.kind === 'robot' || d.kind === 'turn') { simRun(true); return; }
    if (d.kind === 'pan' && !d.moved) onClick(ev, d.target);
  }
  svg.addEventListener('pointerup', endDrag);
  svg.addEventListener('pointercancel', endDrag);

  function onClick(ev, target) {
    const g = target.closest && target.closest('g.locus, g.ellipse-group');
    if (g && g.classList.contains('locus')) {
      const L = S.result.loci[+g.dataset.index];
      selectLocus(+g.dataset.index, nearestParam(L, toWorld(ev.clientX, ev.clientY)));
    } else if (g) {
      const t = onEllipseHover(ev, g);
      S.selected = { source: 'local', index: +g.dataset.index, param: t };
    } else if (S.mode === 'map') {
      selectLocus(null);
    } else {
      S.selected = null; clearWitness(); showInfo(null);
    }
  }

  // Hover on loci: delegated, only while nothing is dragged.
  svg.addEventListener('pointerover', (ev) => {
    if (drag) return;
    const g = ev.target.closest && ev.target.closest('g.locus, g.ellipse-group');
    if (g && ev.target.classList.contains('hit')) {
      if (g.classList.contains('locus')) onLocusHover(ev, g); else onEllipseHover(ev, g);
    }
  });
  svg.addEventListener('pointermove', (ev) => {
    if (drag) return;
    if (!ev.target.classList.contains('hit')) return;
    const g = ev.target.closest('g.locus, g.ellipse-group');
    if (!g) return;
    if (g.classList.contains('locus')) onLocusHover(ev, g); else onEllipseHover(ev, g);
  });
  svg.addEventListener('pointerout', (ev) => {
    if (drag) return;
    if (ev.target.classList.contains('hit')) {
      onLocusLeave();
    }
  });
  svg.addEventListener('pointerleave', () => { $('cursor').textContent = ''; });

  svg.addEventListener('wheel', (ev) => {
    ev.preventDefault();
    zoomAt(Math.exp(-ev.deltaY * (ev.deltaMode === 1 ? 0.05 : 0.0015)), ev.clientX, ev.clientY);
  }, { passive: false });

  function zoomCenter(f) {
    const r = svg.getBoundingClientRect();
    zoomAt(f, r.left + r.width / 2, r.top + r.height / 2);
  }

  // ------------------------------------------------------------ exports
  function sampledArc(L, stepRad) {
    const [lo, hi] = L.theta;
    const n = Math.max(16, Math.ceil((hi - lo) / stepRad));
    const out = [];
    for (let i = 0; i <= n; i++) out.push(arcPoint(L.center, L.basis, lo + ((hi - lo) * i) / n));
    return out;
  }

  /** GeoJSON FeatureCollection of the loci (arcs as LineStrings sampled every 0.5 degrees of theta). */
  function lociToGeoJSON(result) {
    const features = result.loci.map((L, i) => {
      const props = { index: i, kind: L.kind, edges: L.edges, theta: L.theta, witness: L.witness };
      let geometry;
      if (L.kind === 'region') {
        // Each cell a polygon, closed; the server's /api/geojson gives their union.
        geometry = { type: 'MultiPolygon', coordinates: L.cells.map((c) => [[...c.polygon, c.polygon[0]]]) };
        props.area = L.area;
      } else if (L.kind === 'arc') geometry = { type: 'LineString', coordinates: sampledArc(L, 0.5 * DEG) };
      else if (L.kind === 'segment') geometry = { type: 'LineString', coordinates: [L.start, L.end] };
      else geometry = { type: 'Point', coordinates: L.position };
      if (L.kind === 'arc') { props.center = L.center; props.basis = L.basis; }
      return { type: 'Feature', geometry, properties: props };
    });
    return { type: 'FeatureCollection', features, rangeloc: { format: result.format, query: result.query, map: S.map.name } };
  }

  /** The drawing as a standalone SVG document (the current view, without interaction helpers). */
  function svgText() {
    const clone = svg.cloneNode(true);
    clone.setAttribute('xmlns', SVGNS);
    clone.setAttribute('width', S.view.W);
    clone.setAttribute('height', S.view.H);
    clone.setAttribute('viewBox', `0 0 ${S.view.W} ${S.view.H}`);
    clone.removeAttribute('class');
    for (const e of clone.querySelectorAll('.hit, [display="none"]')) e.remove();
    for (const e of clone.querySelectorAll('[class]')) e.removeAttribute('class');
    for (const e of clone.querySelectorAll('[id]')) e.removeAttribute('id');
    const bg = clone.querySelector('rect');
    if (bg) { bg.setAttribute('width', S.view.W); bg.setAttribute('height', S.view.H); }
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + new XMLSerializer().serializeToString(clone);
  }

  function pngBlob(scale = 2) {
    return new Promise((resolve, reject) => {
      const url = URL.createObjectURL(new Blob([svgText()], { type: 'image/svg+xml' }));
      const img = new Image();
      img.onload = () => {
        const canvas = document.createElement('canvas');
        canvas.width = Math.round(S.view.W * scale); canvas.height = Math.round(S.view.H * scale);
        const ctx = canvas.getContext('2d');
        ctx.fillStyle = '#fff';
        ctx.fillRect(0, 0, canvas.width, canvas.height);
        ctx.drawImage(img, 0, 0, canvas.width, canvas.height);
        URL.revokeObjectURL(url);
        canvas.toBlob((b) => (b ? resolve(b) : reject(new Error('PNG encoding failed'))), 'image/png');
      };
      img.onerror = () => { URL.revokeObjectURL(url); reject(new Error('could not render the SVG')); };
      img.src = url;
    });
  }

  async function geojsonText() {
    if (S.mode === 'local') throw new Error('GeoJSON export is for the map view');
    if (!S.result) throw new Error('no result to export');
    if (S.map.features.geojson_export) {
      return JSON.stringify(await api('/api/geojson', S.resultBody), null, 1);
    }
    return JSON.stringify(lociToGeoJSON(S.result), null, 1);
  }

  function jsonText() {
    const data = S.mode === 'local' ? S.local : S.result;
    if (!data) throw new Error('no result to export');
    return JSON.stringify(data, null, 1);
  }

  function save(blob, filename) {
    const a = document.createElement('a');
    a.href = URL.createObjectURL(blob);
    a.download = filename;
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 5000);
  }

  function baseName() {
    const stem = (S.map.name || 'map').replace(/\.[^.]*$/, '').replace(/[^\w.-]+/g, '_');
    return S.mode === 'local' ? `${stem}-local` : `${stem}-loci`;
  }

  async function download(kind) {
    try {
      if (kind === 'json') save(new Blob([jsonText()], { type: 'application/json' }), `${baseName()}.json`);
      else if (kind === 'geojson') save(new Blob([await geojsonText()], { type: 'application/geo+json' }), `${baseName()}.geojson`);
      else if (kind === 'svg') save(new Blob([svgText()], { type: 'image/svg+xml' }), `${baseName()}.svg`);
      else if (kind === 'png') save(await pngBlob(2), `${baseName()}.png`);
    } catch (e) {
      setStatus(`download: ${e.message}`, true);
    }
  }

  // ------------------------------------------------------------ legend
  function drawLegend() {
    const C = S.colors;
    const box = $('legend');
    box.replaceChildren();
    const item = (cls, color, label, dashed) => {
      const d = h('div');
      const sw = h('span', undefined, `swatch ${cls}`);
      if (dashed) sw.style.borderTopColor = color; else sw.style.background = color;
      d.appendChild(sw);
      d.appendChild(document.createTextNode(label));
      box.appendChild(d);
    };
    item('', C.free, 'free space');
    item('line', C.wall, 'walls');
    item('line', C.locus, 'loci');
    item('', C.locus, 'regions (bounded noise)');
    item('dot', C.point, 'isolated poses');
    item('line', C.witness, 'witness rays');
    item('dot', C.truth, 'true robot');
    document.documentElement.style.setProperty('--locus', C.locus);
    document.documentElement.style.setProperty('--truth', C.truth);
    $('sw-actual').style.background = C.locus;
    $('sw-mirror').style.borderTopColor = C.mirror;
  }

  // ------------------------------------------------------------ start
  const queryRun = liveRunner(doLocate, 25);
  const simRun = liveRunner(doSimulate, 15);
  const localRun = liveRunner(doLocal, 25);

  async function start() {
    try {
      const [map, style] = await Promise.all([api('/api/map'), api('/api/style')]);
      S.map = map; S.colors = style.colors;
    } catch (e) {
      setStatus(`cannot load the map: ${e.message}`, true);
      document.body.dataset.state = 'error';
      return;
    }
    $('map-name').textContent = `${S.map.name} · ${S.map.edges} edges`;
    document.title = `rangeloc · ${S.map.name}`;
    S.robot.x = S.map.start[0]; S.robot.y = S.map.start[1]; S.robot.th = S.map.start[2] * DEG;
    const sc = S.map.scale;
    Object.assign(S.params, { d1: +(sc / 6).toPrecision(3), d2: +(sc / 5).toPrecision(3), d3: +(sc / 5).toPrecision(3) });
    drawLegend();
    drawMap();
    setupParams();
    $('tab-map').addEventListener('click', () => setMode('map'));
    $('tab-local').addEventListener('click', () => setMode('local'));
    $('zoom-in').addEventListener('click', () => zoomCenter(1.4));
    $('zoom-out').addEventListener('click', () => zoomCenter(1 / 1.4));
    $('zoom-fit').addEventListener('click', fit);
    $('from-locus').addEventListener('click', () => {
      if (!(S.selected && S.result && S.selected.source === 'loci')) return;
      const L = S.result.loci[S.selected.index];
      setParam('beta', +wallAngleOf(L).toFixed(2), null, true);
      setMode('local');
    });
    for (const kind of ['json', 'geojson', 'svg', 'png']) $(`dl-${kind}`).addEventListener('click', () => download(kind));
    new ResizeObserver(() => { const k = S.view.k; measure(); S.view.k = k; applyView(); }).observe($('stage'));
    fit();
    $('local-layer').setAttribute('display', 'none');
    document.body.dataset.state = 'ready';
    simRun(true);
  }

  window.rangeloc = {
    state: S,
    locateBody,
    localBody,
    idle: () => queryRun.idle() && simRun.idle() && localRun.idle() && document.body.dataset.state === 'ready',
    setRobot(x, y, thetaDeg) { Object.assign(S.robot, { x, y, th: thetaDeg * DEG }); drawRobot(); simRun(true); },
    exports: { json: jsonText, geojson: geojsonText, svg: svgText, lociToGeoJSON,
      png: async () => { const b = await pngBlob(1); return new Promise((res) => { const r = new FileReader(); r.onload = () => res(r.result); r.readAsDataURL(b); }); } },
    toScreen(x, y) {
      const r = svg.getBoundingClientRect(), v = S.view;
      return [r.left + v.W / 2 + v.k * (x - v.cx), r.top + v.H / 2 - v.k * (y - v.cy)];
    },
  };

  start();
})();

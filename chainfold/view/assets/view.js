/* chainfold view: the page's code, hand-written, no dependencies, no network.
 *
 * The data is one gzip'd blob (chainfold/view/page.py): a JSON header and typed arrays, viewed
 * in place. Sections: data, model (link states, the same rules as chainfold/view/timeline.py),
 * fold canvas, timeline and charts, frame table, playback, the test/automation API
 * (window.chainfoldView).
 */
"use strict";
(function () {
  const $ = (id) => document.getElementById(id);
  const errors = [];
  const RH = 20; // frame table row height, px (view.css .frow)
  const COLORS = { waiting: "#c4c9d2", turning: "#f08c00", folded: "#3b6fb6",
                   latched: "#2f9e44", faulted: "#d6336c" };
  const MARKER_COLORS = { injected: "#9c36b5", error: "#e03131", retry: "#f08c00",
                          nack: "#e8590c", host: "#1c7ed6", reboot: "#0c8599", emcy: "#d6336c",
                          estop: "#c92a2a", halt: "#000000", folded: "#2f9e44" };
  const PALETTE = ["#4263eb", "#2f9e44", "#f08c00", "#ae3ec9", "#0c8599", "#e8590c", "#5c940d",
                   "#d6336c", "#1098ad", "#7048e8", "#f59f00", "#868e96", "#37b24d", "#c2255c"];

  function fail(e) {
    const msg = (e && e.message) ? e.message : String(e);
    errors.push(msg);
    const box = $("error");
    box.hidden = false;
    box.textContent = "chainfold view: " + msg;
    console.error("chainfold view:", e);
  }
  window.addEventListener("error", (ev) => fail(ev.error || ev.message));

  // ---- data ------------------------------------------------------------------------------
  async function loadData() {
    const text = $("chainfold-data").textContent.trim();
    let bytes;
    if (Uint8Array.fromBase64) {
      bytes = Uint8Array.fromBase64(text);
    } else {
      const bin = atob(text);
      bytes = new Uint8Array(bin.length);
      for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    }
    if (typeof DecompressionStream === "undefined") {
      throw new Error("this browser has no DecompressionStream (needs Chromium 80+, Firefox 113+, Safari 16.4+)");
    }
    const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
    const buf = await new Response(stream).arrayBuffer();
    const magic = new TextDecoder().decode(new Uint8Array(buf, 0, 4));
    if (magic !== "CFV1") throw new Error("the page's data is not a chainfold view blob");
    const n = new DataView(buf).getUint32(4, true);
    const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 8, n)));
    const A = {};
    for (const [name, [type, off, count]] of Object.entries(head.arrays)) {
      A[name] = new globalThis[type + "Array"](buf, 8 + n + off, count);
    }
    // stored as differences and planes (page.py _arrays): add them up again
    const nf = A.f_cls.length;
    if (A.f_dt) {
      A.f_t = new Float64Array(nf);
      let us = 0;
      for (let i = 0; i < nf; i++) { us += A.f_dt[i]; A.f_t[i] = us / 1e6; }
    }
    A.f_id = new Uint32Array(nf);
    A.f_line = new Uint32Array(nf);
    let line = 0;
    for (let i = 0; i < nf; i++) {
      A.f_id[i] = A.f_idh[i] * 65536 + A.f_idl[i];
      line += A.f_dline[i];
      A.f_line[i] = line;
    }
    A.w_t = new Float64Array(A.w_dk.length);
    let k = 0;
    for (let i = 0; i < A.w_dk.length; i++) { k += A.w_dk[i]; A.w_t[i] = head.load.w0 + k * head.load.window; }
    return { head, A };
  }

  // ---- state shared by the parts ---------------------------------------------------------
  let H, A;                 // header, arrays
  let M = 0;                // links in the timeline
  let T = 0, duration = 0;  // cursor time, seconds from the first frame
  let playing = false, speed = 1, lastTick = 0;
  let selected = -1;        // selected link (0-based) or -1
  let curFrame = -1;        // last frame at or before T
  const drawn = { tips: null, count: 0, states: [0, 0, 0, 0, 0], turning: [], faulted: [],
                  markers: {} };

  // ---- model: link states (chainfold/view/timeline.py) -----------------------------------
  let R_LATCHED, R_LATCH_FAILED;
  function stateOf(k, t) {
    let s = 0;
    if (t >= A.l_start[k]) s = 1;
    const done = t >= A.l_done[k];
    if (done) s = A.l_result[k] === R_LATCHED ? 3 : 2;
    if (t >= A.l_fault[k] || (done && A.l_result[k] === R_LATCH_FAILED)) s = 4;
    return s;
  }
  function vx(i) { return A.l_v[2 * i]; }
  function vy(i) { return A.l_v[2 * i + 1]; }
  // tip of link k+1 while it turns: from straight on to its angle, linearly in time
  function tipAt(k, t) {
    const end = isFinite(A.l_done[k]) ? A.l_done[k] : A.l_fault[k];
    const s = A.l_start[k];
    const u = (!isFinite(end) || end <= s) ? 1 : Math.min(1, Math.max(0, (t - s) / (end - s)));
    const prev = k === 0 ? H.links.base_direction
      : Math.atan2(vy(k) - vy(k - 1), vx(k) - vx(k - 1)) * 180 / Math.PI;
    const a = (prev + u * A.l_angle[k]) * Math.PI / 180;
    const l = Math.hypot(vx(k + 1) - vx(k), vy(k + 1) - vy(k));
    return [vx(k) + l * Math.cos(a), vy(k) + l * Math.sin(a)];
  }
  function roleName(k) { return H.roles[A.l_role[k]]; }
  function dashed(k) { const r = roleName(k); return r === "climb" || r === "connector"; }

  // ---- fold canvas ------------------------------------------------------------------------
  const fold = $("fold");
  const fctx = fold.getContext("2d");
  // screen = (w/2 + (x - cam.x) s, h/2 - (y - cam.y) s); w, h: the canvas' CSS size, read once
  // per draw (reading clientWidth per point costs more than the drawing)
  const cam = { s: 1, x: 0, y: 0, w: 1, h: 1 };
  function sizeCanvas(c) {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, c.clientWidth), h = Math.max(1, c.clientHeight);
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
    }
    const ctx = c.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    return [w, h];
  }
  function fit() {
    const [x0, y0, x1, y1] = H.bounds;
    const w = fold.clientWidth, h = fold.clientHeight;
    cam.w = w; cam.h = h;
    const span = Math.max(x1 - x0, y1 - y0, 1e-9);
    cam.s = 0.92 * Math.min(w / Math.max(x1 - x0, span * 0.05), h / Math.max(y1 - y0, span * 0.05));
    cam.x = (x0 + x1) / 2; cam.y = (y0 + y1) / 2;
  }
  function sx(x) { return cam.w / 2 + (x - cam.x) * cam.s; }
  function sy(y) { return cam.h / 2 - (y - cam.y) * cam.s; }

  function drawFold() {
    const [w, h] = sizeCanvas(fold);
    cam.w = w; cam.h = h;
    const c = fctx;
    c.clearRect(0, 0, w, h);
    const l = H.links.link_length;
    const lw = Math.min(3, Math.max(0.6, 0.12 * l * cam.s));
    if (H.region.length) { // the shape (holes by the even-odd rule)
      c.beginPath();
      for (const ring of H.region) {
        ring.forEach(([x, y], i) => (i ? c.lineTo(sx(x), sy(y)) : c.moveTo(sx(x), sy(y))));
        c.closePath();
      }
      c.fillStyle = "#e7eef8"; c.fill("evenodd");
      c.strokeStyle = "#9fb4d3"; c.lineWidth = 1; c.stroke();
    }
    if (A.p_v) { // the plan, as a ghost under what folded
      c.beginPath();
      const P = A.p_v;
      for (let i = 0; i + 3 < P.length; i += 2) {
        c.moveTo(sx(P[i]), sy(P[i + 1])); c.lineTo(sx(P[i + 2]), sy(P[i + 3]));
      }
      c.strokeStyle = COLORS.waiting; c.lineWidth = Math.max(0.5, lw * 0.6); c.setLineDash([]);
      c.stroke();
    }
    // links grouped by (state, dashed): a handful of paths, whatever the number of links
    const groups = [];
    for (let g = 0; g < 10; g++) groups.push([]);
    const st = drawn.states; st.fill(0);
    drawn.turning = []; drawn.faulted = [];
    if (!drawn.tips || drawn.tips.length !== 2 * (M + 1)) drawn.tips = new Float64Array(2 * (M + 1));
    const tips = drawn.tips;
    let count = 0;
    if (M) { tips[0] = vx(0); tips[1] = vy(0); }
    for (let k = 0; k < M; k++) {
      const s = stateOf(k, T);
      st[s]++;
      if (s === 0) continue;
      let tx = vx(k + 1), ty = vy(k + 1);
      if (s === 1 || (s === 4 && !(T >= A.l_done[k]))) [tx, ty] = tipAt(k, T);
      if (s === 1) drawn.turning.push(k + 1);
      if (s === 4) drawn.faulted.push(k + 1);
      count++;
      tips[2 * count] = tx; tips[2 * count + 1] = ty;
      groups[2 * s + (dashed(k) ? 1 : 0)].push(k, tx, ty);
    }
    drawn.count = count;
    if (selected >= 0 && selected < M && stateOf(selected, T) !== 0) {
      const k = selected;
      const [tx, ty] = stateOf(k, T) === 1 ? tipAt(k, T) : [vx(k + 1), vy(k + 1)];
      c.beginPath(); c.moveTo(sx(vx(k)), sy(vy(k))); c.lineTo(sx(tx), sy(ty));
      c.strokeStyle = "rgba(250,176,5,.55)"; c.lineWidth = lw + 8; c.setLineDash([]); c.stroke();
    }
    const names = H.states;
    for (let g = 2; g < 10; g++) {
      const a = groups[g];
      if (!a.length) continue;
      const s = g >> 1;
      c.beginPath();
      for (let j = 0; j < a.length; j += 3) {
        const k = a[j];
        c.moveTo(sx(vx(k)), sy(vy(k))); c.lineTo(sx(a[j + 1]), sy(a[j + 2]));
      }
      c.strokeStyle = COLORS[names[s]];
      c.lineWidth = s === 1 || s === 4 ? lw * 2 : lw;
      c.setLineDash(g & 1 ? [Math.max(2, 3 * lw), Math.max(2, 2 * lw)] : []);
      c.stroke();
    }
    c.setLineDash([]);
    // latched tips, the link being folded, faults, the base
    const d = Math.max(1.5, lw * 1.2);
    c.beginPath();
    for (const j of [6, 7]) {
      const a = groups[j];
      for (let i = 0; i < a.length; i += 3) c.rect(sx(a[i + 1]) - d / 2, sy(a[i + 2]) - d / 2, d, d);
    }
    c.fillStyle = COLORS.latched; c.fill();
    for (const k of drawn.turning) {
      const [tx, ty] = tipAt(k - 1, T);
      c.beginPath(); c.arc(sx(tx), sy(ty), Math.max(4, lw * 3), 0, 2 * Math.PI);
      c.strokeStyle = COLORS.turning; c.lineWidth = 2; c.stroke();
    }
    for (const k of drawn.faulted) {
      const [tx, ty] = T >= A.l_done[k - 1] ? [vx(k), vy(k)] : tipAt(k - 1, T);
      const r = Math.max(5, lw * 3), x = sx(tx), y = sy(ty);
      c.beginPath(); c.moveTo(x - r, y - r); c.lineTo(x + r, y + r);
      c.moveTo(x - r, y + r); c.lineTo(x + r, y - r);
      c.strokeStyle = COLORS.faulted; c.lineWidth = 2.5; c.stroke();
    }
    if (M) {
      c.fillStyle = "#111";
      c.fillRect(sx(vx(0)) - 4, sy(vy(0)) - 4, 8, 8);
    } else {
      c.fillStyle = "#6b7280"; c.font = "14px system-ui"; c.textAlign = "center";
      c.fillText("no link folded in this log", w / 2, h / 2);
      c.textAlign = "start";
    }
  }

  function pickLink(px, py) {
    let best = -1, bd = 8; // px
    for (let k = 0; k < M; k++) {
      const s = stateOf(k, T);
      if (s === 0) continue;
      const [tx, ty] = s === 1 ? tipAt(k, T) : [vx(k + 1), vy(k + 1)];
      const ax = sx(vx(k)), ay = sy(vy(k)), bx = sx(tx), by = sy(ty);
      const dx = bx - ax, dy = by - ay, L = dx * dx + dy * dy;
      const u = L ? Math.max(0, Math.min(1, ((px - ax) * dx + (py - ay) * dy) / L)) : 0;
      const dd = Math.hypot(ax + u * dx - px, ay + u * dy - py);
      if (dd < bd) { bd = dd; best = k; }
    }
    return best;
  }

  function fmtT(t) { return isFinite(t) ? t.toFixed(6) + " s" : "never"; }
  function linkInfo(k) {
    if (k < 0) return "Click a link to see its node, turn, fold time and frames.";
    const node = k + 1, res = H.results[A.l_result[k]];
    const turn = A.l_turn[k];
    const nf = framesOfNode(node).length;
    const rows = [
      ["node", String(node) + (k >= H.links.n_structure ? " (never folded)" : "")],
      ["part", roleName(k)],
      ["turn", node === 1 ? "laid by the base" : (turn > 0 ? "+" : "") + turn + " (" + (60 * turn) + "°)"],
      ["angle", A.l_angle[k].toFixed(2) + "° measured"],
      ["told to fold", fmtT(A.l_start[k])],
      ["FOLD_DONE", fmtT(A.l_done[k])],
      ["result", res],
      ["fault", isFinite(A.l_fault[k]) ? fmtT(A.l_fault[k]) + " " + (H.fault_codes[A.l_code[k]] || "") : "none"],
      ["now", H.states[stateOf(k, T)]],
      ["frames", nf + ' <button id="show-node">show them</button>'],
    ];
    return "<table>" + rows.map(([a, b]) => "<tr><td>" + a + "</td><td>" + b + "</td></tr>").join("") + "</table>";
  }
  function showLink(k) {
    $("link-info").innerHTML = linkInfo(k);
    const b = $("show-node");
    if (b) b.onclick = () => { $("f-node").value = String(k + 1); applyFilter(); };
  }
  function select(k) {
    selected = k;
    showLink(k);
    drawFold();
  }

  // pan (drag), zoom (wheel), pick (click)
  let drag = null;
  fold.addEventListener("mousedown", (e) => { drag = { x: e.clientX, y: e.clientY, moved: false }; });
  window.addEventListener("mousemove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 2) drag.moved = true;
    if (drag.moved) {
      cam.x -= dx / cam.s; cam.y += dy / cam.s;
      drag.x = e.clientX; drag.y = e.clientY;
      drawFold();
    }
  });
  window.addEventListener("mouseup", (e) => {
    if (drag && !drag.moved && e.target === fold) {
      const r = fold.getBoundingClientRect();
      select(pickLink(e.clientX - r.left, e.clientY - r.top));
    }
    drag = null;
  });
  fold.addEventListener("wheel", (e) => {
    e.preventDefault();
    const r = fold.getBoundingClientRect();
    const px = e.clientX - r.left, py = e.clientY - r.top;
    const wx = cam.x + (px - cam.w / 2) / cam.s;
    const wy = cam.y - (py - cam.h / 2) / cam.s;
    cam.s *= Math.exp(-e.deltaY * 0.0015);
    cam.x = wx - (px - cam.w / 2) / cam.s;
    cam.y = wy + (py - cam.h / 2) / cam.s;
    drawFold();
  }, { passive: false });

  // ---- timeline and charts ----------------------------------------------------------------
  const tl = $("timeline"), loadC = $("load"), kindsC = $("kinds");
  const cache = {};   // offscreen pictures of the static parts, redrawn on resize
  const PAD = 6;
  function tx(t, w) { return PAD + (duration > 0 ? t / duration : 0) * (w - 2 * PAD); }
  function tOfX(x, w) { return Math.max(0, Math.min(duration, (x - PAD) / (w - 2 * PAD) * duration)); }

  function offscreen(c) {
    const [w, h] = sizeCanvas(c);
    const o = document.createElement("canvas");
    o.width = c.width; o.height = c.height;
    const ctx = o.getContext("2d");
    ctx.setTransform(c.width / w, 0, 0, c.height / h, 0, 0);
    return [o, ctx, w, h];
  }

  let lanes = [];
  function buildTimeline() {
    const [o, c, w, h] = offscreen(tl);
    const kinds = H.marker_kinds;
    const present = new Set(A.m_kind);
    lanes = kinds.map((k, i) => i).filter((i) => present.has(i));
    const laneH = 8, top = 2, curveTop = top + laneH * lanes.length + 4;
    // links folded over time (a step curve)
    const done = Array.from(A.l_done.subarray(0, H.links.n_structure)).filter(isFinite).sort((a, b) => a - b);
    c.fillStyle = "#dbe4f0";
    c.beginPath(); c.moveTo(tx(0, w), h);
    let j = 0;
    for (let x = PAD; x <= w - PAD; x++) {
      const t = tOfX(x, w);
      while (j < done.length && done[j] <= t) j++;
      c.lineTo(x, h - (h - curveTop) * (M ? j / M : 0));
    }
    c.lineTo(w - PAD, h); c.closePath(); c.fill();
    // markers, one lane per kind
    const counts = {};
    for (let i = 0; i < A.m_t.length; i++) {
      const k = A.m_kind[i], name = kinds[k];
      const lane = lanes.indexOf(k);
      c.fillStyle = MARKER_COLORS[name] || "#000";
      c.fillRect(Math.round(tx(A.m_t[i], w)) - 1, top + lane * laneH, 2, laneH - 1);
      counts[name] = (counts[name] || 0) + 1;
    }
    drawn.markers = counts;
    c.fillStyle = "#6b7280"; c.font = "10px system-ui";
    c.fillText("links folded", PAD + 2, h - 3);
    cache.tl = o;
  }

  function buildLoad() {
    const [o, c, w, h] = offscreen(loadC);
    const bins = Math.max(1, Math.floor(w - 2 * PAD));
    const peak = new Float64Array(bins);
    const cap = H.load.bitrate * H.load.window;
    for (let i = 0; i < A.w_t.length; i++) {
      const b = Math.min(bins - 1, Math.max(0, Math.floor(duration > 0 ? A.w_t[i] / duration * bins : 0)));
      peak[b] = Math.max(peak[b], A.w_bits[i] / cap);
    }
    const ymax = Math.max(0.01, H.load.max * 1.1);
    c.fillStyle = "#4263eb";
    for (let b = 0; b < bins; b++) {
      if (!peak[b]) continue;
      const y = (h - 12) * Math.min(1, peak[b] / ymax);
      c.fillRect(PAD + b, h - y, 1, y);
    }
    c.fillStyle = "#6b7280"; c.font = "10px system-ui";
    c.fillText((100 * ymax).toFixed(ymax < 0.1 ? 2 : 1) + " %", PAD, 10);
    cache.load = o;
    $("load-note").textContent = "busiest " + (1000 * H.load.window).toFixed(0) + " ms window per pixel at " +
      (H.load.bitrate / 1000) + " kbit/s; mean " + (100 * H.load.mean).toFixed(3) + " %, max " +
      (100 * H.load.max).toFixed(2) + " %";
  }

  const classColor = (i) => PALETTE[i % PALETTE.length];
  function buildKinds() {
    const [o, c, w, h] = offscreen(kindsC);
    const bins = Math.max(1, Math.floor(w - 2 * PAD)), nc = H.classes.length;
    const cnt = new Uint32Array(bins * nc);
    const n = A.f_t.length;
    for (let i = 0; i < n; i++) {
      const b = Math.min(bins - 1, Math.max(0, Math.floor(duration > 0 ? A.f_t[i] / duration * bins : 0)));
      cnt[b * nc + A.f_cls[i]]++;
    }
    let ymax = 1;
    for (let b = 0; b < bins; b++) {
      let s = 0;
      for (let k = 0; k < nc; k++) s += cnt[b * nc + k];
      ymax = Math.max(ymax, s);
    }
    for (let b = 0; b < bins; b++) {
      let y = h;
      for (let k = 0; k < nc; k++) {
        const v = cnt[b * nc + k];
        if (!v) continue;
        const dy = (h - 12) * v / ymax;
        c.fillStyle = classColor(k); c.fillRect(PAD + b, y - dy, 1, dy);
        y -= dy;
      }
    }
    c.fillStyle = "#6b7280"; c.font = "10px system-ui";
    c.fillText(ymax + " frames / px", PAD, 10);
    cache.kinds = o;
  }

  // frames per class up to the cursor, kept incrementally
  let upTo = -1, upCounts = null;
  function kindsLegend() {
    const nc = H.classes.length;
    if (!upCounts) upCounts = new Uint32Array(nc);
    const target = curFrame;
    if (target < upTo) { upCounts.fill(0); upTo = -1; }
    for (let i = upTo + 1; i <= target; i++) upCounts[A.f_cls[i]]++;
    upTo = target;
    const tot = totals();
    $("kinds-legend").innerHTML = H.classes.map((name, k) =>
      '<span><span class="dot" style="background:' + classColor(k) + '"></span> ' + esc(name) + " " +
      upCounts[k] + "/" + tot[k] + "</span>").join("");
  }
  let _tot = null;
  function totals() {
    if (_tot) return _tot;
    _tot = new Uint32Array(H.classes.length);
    for (let i = 0; i < A.f_cls.length; i++) _tot[A.f_cls[i]]++;
    return _tot;
  }

  function blitWithCursor(c, img) {
    const [w, h] = sizeCanvas(c);
    const ctx = c.getContext("2d");
    ctx.clearRect(0, 0, w, h);
    if (img) ctx.drawImage(img, 0, 0, w, h);
    const x = tx(T, w);
    ctx.fillStyle = "#fa5252"; ctx.fillRect(Math.round(x) - 1, 0, 2, h);
  }
  function drawTimes() {
    blitWithCursor(tl, cache.tl);
    blitWithCursor(loadC, cache.load);
    blitWithCursor(kindsC, cache.kinds);
  }
  function rebuildCharts() { buildTimeline(); buildLoad(); buildKinds(); drawTimes(); }

  function seekFromEvent(e, c) {
    const r = c.getBoundingClientRect();
    seek(tOfX(e.clientX - r.left, r.width));
  }
  for (const c of [tl, loadC, kindsC]) {
    let down = false;
    c.addEventListener("mousedown", (e) => { down = true; seekFromEvent(e, c); });
    window.addEventListener("mousemove", (e) => { if (down) seekFromEvent(e, c); });
    window.addEventListener("mouseup", () => { down = false; });
  }
  tl.addEventListener("mousemove", (e) => {
    const r = tl.getBoundingClientRect();
    const x = e.clientX - r.left;
    let best = -1, bd = 4;
    for (let i = 0; i < A.m_t.length; i++) {
      const d = Math.abs(tx(A.m_t[i], r.width) - x);
      if (d < bd) { bd = d; best = i; }
    }
    tl.title = best < 0 ? "" : markerText(best);
  });

  function markerText(i) {
    const kind = H.marker_kinds[A.m_kind[i]];
    let s = kind + " at " + A.m_t[i].toFixed(6) + " s";
    if (kind === "injected") s += ": " + H.injected_kinds[A.m_sub[i]];
    else if (kind === "halt") s += ": " + H.outcome.reason;
    else if (A.m_frame[i] >= 0) s += ": " + describe(A.m_frame[i]).text;
    return s;
  }

  // ---- frames: decoding and the table -----------------------------------------------------
  let fdataOffsets = null;
  function dataOf(i) {
    if (!fdataOffsets) {
      fdataOffsets = new Uint32Array(A.f_len.length + 1);
      for (let j = 0; j < A.f_len.length; j++) fdataOffsets[j + 1] = fdataOffsets[j] + A.f_len[j];
    }
    return A.f_data.subarray(fdataOffsets[i], fdataOffsets[i + 1]);
  }
  function bits(d, shift, n) { // little-endian bit field, up to 53 bits
    let v = 0, mul = 1;
    for (let b = 0; b < n; b++) {
      const p = shift + b;
      if ((d[p >> 3] >> (p & 7)) & 1) v += mul;
      mul *= 2;
    }
    return v;
  }
  function signalValues(spec, d) {
    const out = {};
    for (const [name, shift, n, signed, scale, offset, fmt, , , choices] of spec.signals) {
      let raw = bits(d, shift, n);
      if (signed && raw >= 2 ** (n - 1)) raw -= 2 ** n;
      let v;
      if (choices) v = choices[String(raw)] !== undefined ? choices[String(raw)] : raw;
      else if (scale === 1 && offset === 0) v = raw;
      else {
        const inv = 1 / scale;
        v = (scale < 1 && Math.abs(inv - Math.round(inv)) < 1e-9 && offset === 0)
          ? raw / Math.round(inv) : raw * scale + offset;
      }
      out[name] = v;
    }
    return out;
  }
  function fmtSignal(sig, v) {
    const [name, , , , , , fmt, digits, unit] = sig;
    if (fmt === "turn") return name + "=" + (v > 0 ? "+" : "") + v + "(" + (v * 60 > 0 ? "+" : "") + (60 * v) + "deg)";
    if (fmt === "hex") return name + "=0x" + v.toString(16).toUpperCase().padStart(8, "0");
    if (fmt === "fixed") return name + "=" + v.toFixed(digits) + unit;
    return name + "=" + v + (fmt === "int" ? unit : "");
  }
  function hex(n, w) { return n.toString(16).toUpperCase().padStart(w, "0"); }
  function idText(i) {
    const id = A.f_id[i], fl = A.f_flags[i];
    if (fl & 4) return hex((id & 0x1FFFFFFF) | 0x20000000, 8);
    return fl & 1 ? hex(id, 8) : hex(id, 3);
  }
  // {kind, msg, node, who, signals, text} of frame i
  function describe(i) {
    const cls = H.classes[A.f_cls[i]];
    const d = dataOf(i);
    const spec = H.messages[cls];
    if (spec) {
      const node = A.f_id[i] & H.node_mask;
      const sig = signalValues(spec, d);
      let who, text;
      if (cls === "PLAN_CHUNK") {
        who = "chunk " + node;
        const turns = [];
        for (let j = 0; j < 20; j++) { const t = sig["Turn" + j]; turns.push((t > 0 ? "+" : "") + t); }
        text = "Session=" + sig.Session + " Turns[" + 20 * node + ".." + (20 * node + 19) + "]=" + turns.join(",");
      } else {
        who = spec.host ? (node === 0 ? "to all" : "to " + node) : "from " + node;
        text = spec.signals.map((s) => fmtSignal(s, sig[s[0]])).join(" ");
      }
      return { kind: "msg", msg: cls, node, who, signals: sig, text: cls + " " + who + " " + text, sigText: text };
    }
    if (cls === "error") {
      const id = A.f_id[i] & 0x1FFFFFFF;
      const names = H.err_classes.filter(([b]) => id & b).map(([, n]) => n);
      const t = names.length ? names.join(",") : "unspecified";
      return { kind: "error", msg: "ERROR", node: null, who: "", signals: null, text: "ERROR " + t, sigText: t };
    }
    const reason = cls.replace(/^foreign:/, "");
    const raw = (A.f_flags[i] & 2) ? "R" + d.length : Array.from(d, (b) => hex(b, 2)).join(" ");
    return { kind: "foreign", msg: "(not ours)", node: null, who: "", signals: null,
             text: "(not ours) " + reason + " " + raw, sigText: reason + "  " + raw };
  }

  let rows = null;          // frame indices matching the filter (null: all)
  const byNode = new Map(); // node -> frame indices (from it and to it)
  function framesOfNode(node) {
    if (byNode.has(node)) return byNode.get(node);
    const out = [];
    const chunk = H.classes.indexOf("PLAN_CHUNK");
    for (let i = 0; i < A.f_id.length; i++) {
      const c = A.f_cls[i];
      if (c === chunk || !H.messages[H.classes[c]]) continue;
      if ((A.f_id[i] & H.node_mask) === node) out.push(i);
    }
    const a = Int32Array.from(out);
    byNode.set(node, a);
    return a;
  }
  function applyFilter() {
    const nv = $("f-node").value.trim();
    const mv = $("f-msg").value;
    let idx = null;
    if (nv !== "") idx = framesOfNode(Number(nv));
    if (mv !== "") {
      const c = Number(mv);
      const src = idx || { length: A.f_cls.length };
      const out = [];
      for (let j = 0; j < src.length; j++) {
        const i = idx ? idx[j] : j;
        if (A.f_cls[i] === c) out.push(i);
      }
      idx = Int32Array.from(out);
    }
    rows = idx;
    shownKey = "";
    $("f-spacer").style.height = (nRows() * RH) + "px";
    $("f-count").textContent = nRows() + " of " + A.f_t.length + " frames";
    followCursor(true);
    renderRows();
  }
  function nRows() { return rows ? rows.length : A.f_t.length; }
  function rowFrame(r) { return rows ? rows[r] : r; }
  function rowOfFrame(i) { // last row whose frame is <= i
    if (!rows) return i;
    let lo = 0, hi = rows.length - 1, best = -1;
    while (lo <= hi) { const mid = (lo + hi) >> 1; if (rows[mid] <= i) { best = mid; lo = mid + 1; } else hi = mid - 1; }
    return best;
  }
  const markedFrames = new Set();
  function esc(s) { return String(s).replace(/[&<>]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;" }[c])); }
  let shownRows = 0, shownKey = "";
  function renderRows() {
    const fv = $("f-view");
    const first = Math.max(0, Math.floor(fv.scrollTop / RH) - 2);
    const last = Math.min(nRows(), first + Math.ceil(fv.clientHeight / RH) + 5);
    const key = first + ":" + last + ":" + curFrame + ":" + (rows ? rows.length : -1);
    if (key === shownKey) return; // the same rows as on screen
    shownKey = key;
    let html = "";
    for (let r = first; r < last; r++) {
      const i = rowFrame(r);
      const d = describe(i);
      let cl = "frow";
      if (i === curFrame) cl += " cur";
      if (d.kind === "foreign") cl += " foreign";
      if (d.kind === "error") cl += " errf";
      if (markedFrames.has(i)) cl += " mark";
      html += '<div class="' + cl + '" data-i="' + i + '"><span>' + A.f_line[i] + "</span><span>" +
        A.f_t[i].toFixed(6) + "</span><span>" + idText(i) + "</span><span>" + esc(d.who) +
        "</span><span>" + esc(d.msg) + '</span><span title="' + esc(d.sigText) + '">' + esc(d.sigText) + "</span></div>";
    }
    const box = $("f-rows");
    box.style.transform = "translateY(" + first * RH + "px)";
    box.innerHTML = html;
    shownRows = last - first;
  }
  $("f-view").addEventListener("scroll", renderRows);
  $("f-rows").addEventListener("click", (e) => {
    const row = e.target.closest(".frow");
    if (row) seek(A.f_t[Number(row.dataset.i)]);
  });
  function followCursor(force) {
    if (!$("f-follow").checked && !force) return;
    const r = rowOfFrame(curFrame);
    const fv = $("f-view");
    if (r < 0) { fv.scrollTop = 0; return; }
    const y = r * RH;
    if (force || y < fv.scrollTop || y > fv.scrollTop + fv.clientHeight - RH) {
      fv.scrollTop = Math.max(0, y - fv.clientHeight / 2);
    }
  }
  function frameAt(t) { // last frame with time <= t (frames in log order)
    const f = A.f_t;
    let lo = 0, hi = f.length - 1, best = -1;
    while (lo <= hi) { const mid = (lo + hi) >> 1; if (f[mid] <= t) { best = mid; lo = mid + 1; } else hi = mid - 1; }
    return best;
  }

  // ---- playback ---------------------------------------------------------------------------
  const timings = {}; // ms spent in the parts of the last render (bench/view.py prints them)
  function timed(name, f) { const t0 = performance.now(); f(); timings[name] = performance.now() - t0; }
  function render() {
    curFrame = frameAt(T);
    timed("fold", drawFold);
    timed("charts", drawTimes);
    timed("text", () => {
      const folded = drawn.states[2] + drawn.states[3];
      $("clock").textContent = "t = " + T.toFixed(3) + " s of " + duration.toFixed(3) + " s";
      $("progress").textContent = folded + " of " + H.links.n_structure + " links folded" +
        (drawn.states[4] ? ", " + drawn.states[4] + " faulted" : "") +
        (drawn.turning.length ? ", turning: node " + drawn.turning.join(", ") : "");
      $("scrub").value = String(Math.round(duration > 0 ? T / duration * 1e6 : 0));
      $("play").innerHTML = playing ? "&#10073;&#10073;" : "&#9654;";
    });
    timed("table", () => { if ($("f-follow").checked) followCursor(false); renderRows(); });
    timed("legend", kindsLegend);
    if (selected >= 0) showLink(selected);
  }
  function seek(t) { T = Math.max(0, Math.min(duration, Number(t) || 0)); render(); }
  function tick(now) {
    if (!playing) return;
    const dt = (now - lastTick) / 1000;
    lastTick = now;
    T = Math.min(duration, T + dt * speed);
    if (T >= duration) playing = false;
    render();
    if (playing) requestAnimationFrame(tick);
  }
  function play() {
    if (T >= duration) T = 0;
    playing = true; lastTick = performance.now();
    requestAnimationFrame(tick);
    render();
  }
  function pause() { playing = false; render(); }
  function stepMarker(dir) {
    let best = null;
    for (let i = 0; i < A.m_t.length; i++) {
      const t = A.m_t[i];
      if (dir > 0 ? t > T + 1e-9 && (best === null || t < best) : t < T - 1e-9 && (best === null || t > best)) best = t;
    }
    if (best !== null) seek(best);
  }

  function setupControls() {
    const sel = $("speed");
    const auto = duration > 0 ? duration / 20 : 1;
    const speeds = [];
    for (let e = -1; e <= 5; e++) for (const m of [1, 2, 5]) speeds.push(+(m * 10 ** e).toPrecision(3));
    let def = speeds[0];
    for (const s of speeds) if (Math.abs(Math.log(s / auto)) < Math.abs(Math.log(def / auto))) def = s;
    sel.innerHTML = speeds.map((s) => '<option value="' + s + '"' + (s === def ? " selected" : "") + ">" + s + "×</option>").join("");
    speed = def;
    sel.onchange = () => { speed = Number(sel.value); };
    $("play").onclick = () => (playing ? pause() : play());
    $("prev").onclick = () => stepMarker(-1);
    $("next").onclick = () => stepMarker(1);
    $("fit").onclick = () => { fit(); drawFold(); };
    $("scrub").oninput = (e) => seek(Number(e.target.value) / 1e6 * duration);
    const fm = $("f-msg");
    fm.innerHTML = '<option value="">any</option>' + H.classes.map((c, i) => '<option value="' + i + '">' + esc(c) + "</option>").join("");
    fm.onchange = applyFilter;
    $("f-node").oninput = applyFilter;
    window.addEventListener("keydown", (e) => {
      if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT") return;
      if (e.key === " ") { e.preventDefault(); playing ? pause() : play(); }
      else if (e.key === ",") stepMarker(-1);
      else if (e.key === ".") stepMarker(1);
      else if (e.key === "f") { fit(); drawFold(); }
      else if (e.key === "Home") seek(0);
      else if (e.key === "End") seek(duration);
    });
    let pending = false;
    window.addEventListener("resize", () => {
      if (pending) return;
      pending = true;
      requestAnimationFrame(() => { pending = false; rebuildCharts(); render(); });
    });
  }

  function header() {
    const o = H.outcome, rep = H.report;
    const cls = o.ok ? "ok" : (o.outcome === "halted" ? "bad" : "other");
    $("outcome").innerHTML = '<span class="badge ' + cls + '">' + esc(o.outcome) + "</span>" + esc(o.reason) +
      (o.source === "log" ? ' <span class="facts">(from the log)</span>' : "");
    const r = H.recon;
    const facts = [
      (rep && rep.ok ? r.n_links : r.n_links + (r.expected ? " of " + r.expected : "")) + " links folded",
      H.log.frames + " frames (" + H.log.ours + " ours" + (H.log.malformed ? ", " + H.log.malformed + " malformed lines skipped" : "") + ")",
      duration.toFixed(3) + " s" + (H.log.t0 > 1e8 ? " from " + new Date(H.log.t0 * 1000).toISOString().replace("T", " ").replace(/\.\d+Z$/, " UTC") : ""),
      "l = " + +H.links.link_length.toPrecision(4),
    ];
    if (rep && rep.faults) {
      facts.push("injected faults " + rep.faults.injected + ", host retries " + rep.faults.host_retries);
    }
    $("facts").textContent = facts.join(" · ");
    const legend = [["waiting", "waiting (plan)"], ["turning", "turning"], ["folded", "folded"],
                    ["latched", "latched"], ["faulted", "faulted"]];
    $("legend").innerHTML = legend.map(([k, t]) => '<span><span class="sw" style="border-color:' + COLORS[k] + '"></span>' + t + "</span>").join("") +
      '<span><span class="sw dash" style="border-color:#555"></span>climbing / connector</span>';
    const counts = {};
    for (const k of A.m_kind) counts[H.marker_kinds[k]] = (counts[H.marker_kinds[k]] || 0) + 1;
    const ml = $("marker-legend");
    ml.innerHTML = H.marker_kinds.filter((k) => counts[k]).map((k) =>
      '<div data-kind="' + k + '"><span class="dot" style="background:' + MARKER_COLORS[k] + '"></span>' + k +
      '<span class="n">' + counts[k] + "</span></div>").join("") || "none";
    ml.onclick = (e) => {
      const div = e.target.closest("[data-kind]");
      if (!div) return;
      const k = H.marker_kinds.indexOf(div.dataset.kind);
      let best = null;
      for (let i = 0; i < A.m_t.length; i++) {
        if (A.m_kind[i] === k && A.m_t[i] > T + 1e-9 && (best === null || A.m_t[i] < best)) best = A.m_t[i];
      }
      if (best === null) for (let i = 0; i < A.m_t.length; i++) if (A.m_kind[i] === k) { best = A.m_t[i]; break; }
      if (best !== null) seek(best);
    };
    const notes = (H.notes || []).slice();
    if (r.stopped && !(rep && rep.ok)) notes.push("reconstruction: " + r.stopped);
    for (const a of r.anomalies) notes.push("reconstruction: " + a);
    $("notes").innerHTML = notes.map((n) => "<div>" + esc(n) + "</div>").join("");
    for (let i = 0; i < A.m_frame.length; i++) if (A.m_frame[i] >= 0) markedFrames.add(A.m_frame[i]);
  }

  // ---- the API the tests (and anyone scripting the page) use -----------------------------
  const api = {
    ready: false,
    errors,
    state() {
      const tips = [];
      for (let i = 0; i <= drawn.count && drawn.tips; i++) tips.push([drawn.tips[2 * i], drawn.tips[2 * i + 1]]);
      const st = {};
      H.states.forEach((s, i) => { st[s] = drawn.states[i]; });
      return {
        time: T, duration, playing, speed,
        links: { m: M, n_structure: H.links.n_structure, drawn: drawn.count, states: st,
                 turning: drawn.turning.slice(), faulted: drawn.faulted.slice() },
        structure: M ? tips : [],
        frames: { log: A.f_t.length, table: nRows(), rendered_rows: shownRows, current: curFrame },
        markers: Object.assign({}, drawn.markers),
        outcome: H.outcome, outcome_text: $("outcome").textContent,
        selected: selected < 0 ? null : selected + 1,
        errors: errors.slice(),
      };
    },
    seek, play, pause,
    setSpeed(s) { speed = Number(s); },
    toEnd() { seek(duration); },
    select(node) { select(node - 1); },
    filter(node, msg) {
      $("f-node").value = node == null ? "" : String(node);
      $("f-msg").value = msg == null ? "" : String(H.classes.indexOf(msg));
      applyFilter();
      return nRows();
    },
    decode(i) { const d = describe(i); return { kind: d.kind, msg: d.kind === "msg" ? d.msg : null, node: d.kind === "msg" ? d.node : null, signals: d.signals, text: d.text }; },
    markerList() {
      const out = [];
      for (let i = 0; i < A.m_t.length; i++) out.push({ t: A.m_t[i], kind: H.marker_kinds[A.m_kind[i]], frame: A.m_frame[i], text: markerText(i) });
      return out;
    },
    linkScreen(node) { // the middle of a drawn link, in CSS pixels of the fold canvas
      const k = node - 1;
      const [tx, ty] = stateOf(k, T) === 1 ? tipAt(k, T) : [vx(k + 1), vy(k + 1)];
      return [(sx(vx(k)) + sx(tx)) / 2, (sy(vy(k)) + sy(ty)) / 2];
    },
    linkStates(t) { const out = []; for (let k = 0; k < M; k++) out.push(stateOf(k, t)); return out; },
    benchDraw(n) {
      const t0 = performance.now();
      for (let i = 0; i < n; i++) drawFold();
      return (performance.now() - t0) / n;
    },
    header: () => H,
    timings: () => Object.assign({}, timings),
  };
  window.chainfoldView = api;

  loadData().then((d) => {
    H = d.head; A = d.A;
    M = H.links.m;
    R_LATCHED = H.results.indexOf("latched");
    R_LATCH_FAILED = H.results.indexOf("latch_failed");
    duration = H.log.duration;
    header();
    setupControls();
    fit();
    rebuildCharts();
    T = duration; // open on the outcome; play starts from the beginning
    applyFilter();
    render();
    requestAnimationFrame(() => {
      performance.mark("chainfold-first-paint");
      api.ready = true;
      document.body.dataset.ready = "1";
    });
  }).catch(fail);
})();

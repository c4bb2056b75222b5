// The map panel: occupancy grid, C-space overlay, poses, traces, scan, path and goal on a canvas,
// with pan (right/middle drag or shift-drag), zoom (wheel), click = goal, drag = goal + heading,
// and a "Set pose" mode (drag = pose estimate). Colours are the theme's (web/js/theme.js).

import { cssVar } from "./theme.js";

/** The theme's colours of what the map draws. */
function themeColours() {
  return {
    slam: cssVar("--slam"), odometry: cssVar("--odom"), truth: cssVar("--truth"),
    scan: cssVar("--scan"), path: cssVar("--path"), goal: cssVar("--goal"),
    grid: cssVar("--canvas-grid"), bg: cssVar("--canvas-bg"), text: cssVar("--canvas-text"),
    overlay: cssVar("--overlay-bg"),
  };
}
let COLORS = themeColours();
const DRAG_MIN_PX = 6; // below this a press-release is a click, not a drag
const ROBOT_RADIUS_M = 0.06; // drawn size of the MaeBot (80 mm track, a little larger body)

/**
 * What a gesture on the map does.
 * @typedef {Object} MapActions
 * @property {(x: number, y: number, theta: number|null) => void} setGoal
 * @property {(x: number, y: number, theta: number) => void} setPose
 * @property {(x: number, y: number, theta: number|null) => void} addWaypoint
 * @property {(p: number[]|null) => void} [onCursor] the world point under the pointer
 * @property {(on: boolean) => void} [onFollowChange]
 */

export class MapView {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {import("./state.js").Store} store
   * @param {import("./mapgrid.js").MapFrames} frames
   * @param {MapActions} actions
   */
  constructor(canvas, store, frames, actions) {
    this.canvas = canvas;
    this.ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));
    this.store = store;
    this.frames = frames;
    this.actions = actions;
    this.view = { cx: 0, cy: 0, scale: 80 }; // world centre (m) and px per m (CSS px)
    /** @type {Record<string, boolean>} */
    this.layers = { slam: true, odometry: true, truth: true, traces: true, scan: true, path: true, cspace: false, gridlines: true };
    /** @type {"goal"|"waypoints"|"pose"} what a click or drag does */
    this.mode = "goal";
    this.follow = false;
    this.fitted = false;
    this.autoFit = true;
    /** @type {any} {kind: 'pan'|'aim'|'pinch', ...} */
    this.gesture = null;
    /** @type {Map<number, number[]>} pointerId -> [px, py] of touch pointers down */
    this.touches = new Map();
    /** @type {number[]|null} world point under the pointer */
    this.cursor = null;
    this.dirty = true;
    this.drawCount = 0;
    this.bindEvents();
    new ResizeObserver(() => requestAnimationFrame(() => this.resize())).observe(canvas);
    this.resize();
    const loop = () => {
      requestAnimationFrame(loop); // first: one bad frame must not stop the drawing
      if (this.dirty) this.draw();
    };
    requestAnimationFrame(loop);
  }

  invalidate() { this.dirty = true; }

  /** The theme changed: new colours, the grid repainted. */
  refreshColours() {
    COLORS = themeColours();
    this.frames.repaint();
    this.dirty = true;
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(this.canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(this.canvas.clientHeight * dpr));
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
    this.dirty = true;
  }

  // CSS-pixel coordinates inside the canvas <-> world metres.
  toWorld(px, py) {
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    return [this.view.cx + (px - w / 2) / this.view.scale, this.view.cy - (py - h / 2) / this.view.scale];
  }

  toScreen(x, y) {
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    return [w / 2 + (x - this.view.cx) * this.view.scale, h / 2 - (y - this.view.cy) * this.view.scale];
  }

  // Fit the known part of the map (cells ever non-zero), or the whole grid if none is known.
  fit() {
    const layer = this.frames.map, m = layer.meta;
    if (!m) return;
    const k = layer.known || { c0: 0, r0: 0, c1: m.width - 1, r1: m.height - 1 };
    const margin = 4; // cells
    const x0 = m.origin_x_m + (k.c0 - margin) * m.cell_size_m, x1 = m.origin_x_m + (k.c1 + 1 + margin) * m.cell_size_m;
    const y0 = m.origin_y_m + (k.r0 - margin) * m.cell_size_m, y1 = m.origin_y_m + (k.r1 + 1 + margin) * m.cell_size_m;
    const wM = Math.max(1, x1 - x0), hM = Math.max(1, y1 - y0);
    this.view.cx = (x0 + x1) / 2;
    this.view.cy = (y0 + y1) / 2;
    const sx = this.canvas.clientWidth / wM, sy = this.canvas.clientHeight / hM;
    this.view.scale = Math.min(400, Math.max(5, Math.min(sx, sy) * 0.95));
    this.fitted = true;
    this.dirty = true;
  }

  // The view follows the growing map until the user pans or zooms (F or Fit re-enables it).
  onMapUpdate() {
    if (this.autoFit) this.fit();
    this.dirty = true;
  }

  eventPoint(ev) {
    const r = this.canvas.getBoundingClientRect();
    return [ev.clientX - r.left, ev.clientY - r.top];
  }

  bindEvents() {
    const c = this.canvas;
    c.addEventListener("contextmenu", (ev) => ev.preventDefault());
    c.addEventListener("pointerdown", (ev) => {
      c.focus();
      const [px, py] = this.eventPoint(ev);
      if (ev.pointerType === "touch") {
        this.touches.set(ev.pointerId, [px, py]);
        if (this.touches.size === 2) { // a second finger: pinch-zoom and pan, no goal
          c.setPointerCapture(ev.pointerId);
          this.startPinch();
          ev.preventDefault();
          return;
        }
      }
      const pan = ev.button === 1 || ev.button === 2 || (ev.button === 0 && ev.shiftKey);
      if (!pan && ev.button !== 0) return;
      c.setPointerCapture(ev.pointerId);
      if (pan) {
        this.gesture = { kind: "pan", px, py, cx: this.view.cx, cy: this.view.cy };
        c.classList.add("panning");
      } else {
        const [x, y] = this.toWorld(px, py);
        this.gesture = { kind: "aim", px, py, x, y, theta: null, mode: this.mode };
      }
      ev.preventDefault();
    });
    c.addEventListener("pointermove", (ev) => {
      const [px, py] = this.eventPoint(ev);
      if (this.touches.has(ev.pointerId)) this.touches.set(ev.pointerId, [px, py]);
      this.cursor = this.toWorld(px, py);
      const g = this.gesture;
      if (g && g.kind === "pinch") {
        this.movePinch(g);
      } else if (g && g.kind === "pan") {
        this.autoFit = false;
        this.view.cx = g.cx - (px - g.px) / this.view.scale;
        this.view.cy = g.cy + (py - g.py) / this.view.scale;
        this.follow = false;
        this.actions.onFollowChange?.(false);
      } else if (g && g.kind === "aim") {
        if (Math.hypot(px - g.px, py - g.py) >= DRAG_MIN_PX) {
          const [x, y] = this.toWorld(px, py);
          g.theta = Math.atan2(y - g.y, x - g.x);
        }
      }
      this.actions.onCursor?.(this.cursor);
      this.dirty = true;
    });
    const finish = (ev) => {
      this.touches.delete(ev.pointerId);
      const g = this.gesture;
      if (g && g.kind === "pinch" && this.touches.size > 0) return; // until the last finger lifts
      this.gesture = null;
      c.classList.remove("panning");
      if (!g) return;
      if (ev.type === "pointercancel") { this.dirty = true; return; }
      if (g.kind === "aim") {
        if (g.mode === "pose") this.actions.setPose(g.x, g.y, g.theta ?? this.currentTheta());
        else if (g.mode === "waypoints") this.actions.addWaypoint(g.x, g.y, g.theta);
        else this.actions.setGoal(g.x, g.y, g.theta);
      }
      this.dirty = true;
    };
    c.addEventListener("pointerup", finish);
    c.addEventListener("pointercancel", finish);
    c.addEventListener("pointerleave", () => { this.cursor = null; this.actions.onCursor?.(null); });
    c.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      this.autoFit = false;
      const [px, py] = this.eventPoint(ev);
      const [wx, wy] = this.toWorld(px, py);
      const k = Math.exp(-ev.deltaY * (ev.deltaMode === 1 ? 0.05 : 0.0015));
      this.view.scale = Math.min(2000, Math.max(3, this.view.scale * k));
      // keep the point under the cursor fixed
      const [nx, ny] = this.toWorld(px, py);
      this.view.cx += wx - nx;
      this.view.cy += wy - ny;
      this.dirty = true;
    }, { passive: false });
  }

  startPinch() {
    const [a, b] = [...this.touches.values()];
    const mid = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2];
    this.gesture = {
      kind: "pinch",
      d0: Math.max(1, Math.hypot(a[0] - b[0], a[1] - b[1])),
      world: this.toWorld(mid[0], mid[1]),
      scale0: this.view.scale,
    };
    this.autoFit = false;
    this.follow = false;
    this.actions.onFollowChange?.(false);
  }

  // Two fingers: the distance sets the zoom, the world point under their midpoint stays there.
  movePinch(g) {
    if (this.touches.size < 2) return;
    const [a, b] = [...this.touches.values()];
    const mid = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2];
    const d = Math.max(1, Math.hypot(a[0] - b[0], a[1] - b[1]));
    this.view.scale = Math.min(2000, Math.max(3, (g.scale0 * d) / g.d0));
    const [wx, wy] = this.toWorld(mid[0], mid[1]);
    this.view.cx += g.world[0] - wx;
    this.view.cy += g.world[1] - wy;
  }

  currentTheta() {
    const [, p] = this.store.bestPose();
    return p ? p.theta : 0;
  }

  draw() {
    this.dirty = false;
    this.drawCount += 1;
    const ctx = this.ctx;
    const dpr = this.canvas.width / Math.max(1, this.canvas.clientWidth);
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    if (!this.fitted && this.frames.map.meta) this.fit();
    if (this.follow) {
      const [, p] = this.store.bestPose();
      if (p) { this.view.cx = p.x; this.view.cy = p.y; }
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = COLORS.bg;
    ctx.fillRect(0, 0, w, h);

    // World transform: metres, y up.
    const s = this.view.scale;
    ctx.setTransform(dpr * s, 0, 0, -dpr * s, dpr * (w / 2 - this.view.cx * s), dpr * (h / 2 + this.view.cy * s));
    ctx.imageSmoothingEnabled = false;
    this.drawGrid(this.frames.map);
    if (this.layers.cspace) this.drawGrid(this.frames.cspace);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);

    if (this.layers.gridlines) this.drawGridlines(w, h);
    if (this.layers.traces) for (const src of ["truth", "odometry", "slam"]) if (this.layers[src]) this.drawTrace(src);
    if (this.layers.path) this.drawPath();
    if (this.layers.scan) this.drawScan();
    this.drawWaypoints();
    this.drawPausedGoal();
    this.drawGoal(this.store.goal, COLORS.goal);
    for (const src of ["truth", "odometry", "slam"]) if (this.layers[src] && this.store.poses[src]) this.drawRobot(this.store.poses[src], COLORS[src]);
    this.drawGesture();
    this.drawScaleBar(w, h);
  }

  drawGrid(layer) {
    const m = layer.meta;
    if (!m) return;
    this.ctx.drawImage(layer.canvas, m.origin_x_m, m.origin_y_m, m.width * m.cell_size_m, m.height * m.cell_size_m);
  }

  drawGridlines(w, h) {
    const ctx = this.ctx;
    const step = niceStep(80 / this.view.scale);
    const [x0, y1] = this.toWorld(0, 0), [x1, y0] = this.toWorld(w, h);
    ctx.strokeStyle = COLORS.grid;
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
      const [sx] = this.toScreen(x, 0);
      ctx.moveTo(Math.round(sx) + 0.5, 0); ctx.lineTo(Math.round(sx) + 0.5, h);
    }
    for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
      const [, sy] = this.toScreen(0, y);
      ctx.moveTo(0, Math.round(sy) + 0.5); ctx.lineTo(w, Math.round(sy) + 0.5);
    }
    ctx.stroke();
    // map-frame axes at the origin
    const [ox, oy] = this.toScreen(0, 0);
    ctx.lineWidth = 2;
    ctx.strokeStyle = "rgba(239,68,68,0.8)"; ctx.beginPath(); ctx.moveTo(ox, oy); ctx.lineTo(ox + 24, oy); ctx.stroke();
    ctx.strokeStyle = "rgba(34,197,94,0.8)"; ctx.beginPath(); ctx.moveTo(ox, oy); ctx.lineTo(ox, oy - 24); ctx.stroke();
  }

  drawTrace(src) {
    const pts = this.store.traces[src];
    if (pts.length < 2) return;
    const ctx = this.ctx;
    ctx.strokeStyle = COLORS[src];
    ctx.globalAlpha = 0.7;
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    let [sx, sy] = this.toScreen(pts[0][0], pts[0][1]);
    ctx.moveTo(sx, sy);
    for (let i = 1; i < pts.length; i++) {
      [sx, sy] = this.toScreen(pts[i][0], pts[i][1]);
      ctx.lineTo(sx, sy);
    }
    const p = this.store.poses[src];
    if (p) { [sx, sy] = this.toScreen(p.x, p.y); ctx.lineTo(sx, sy); }
    ctx.stroke();
    ctx.globalAlpha = 1;
  }

  drawPath() {
    const path = this.store.path;
    if (!path || path.length < 1) return;
    const ctx = this.ctx;
    ctx.strokeStyle = COLORS.path;
    ctx.fillStyle = COLORS.path;
    ctx.lineWidth = 2.5;
    ctx.setLineDash([8, 5]);
    ctx.beginPath();
    path.forEach((p, i) => {
      const [sx, sy] = this.toScreen(p.x, p.y);
      if (i === 0) ctx.moveTo(sx, sy); else ctx.lineTo(sx, sy);
    });
    ctx.stroke();
    ctx.setLineDash([]);
    for (const p of path) {
      const [sx, sy] = this.toScreen(p.x, p.y);
      ctx.beginPath(); ctx.arc(sx, sy, 2.5, 0, 2 * Math.PI); ctx.fill();
    }
  }

  drawScan() {
    const scan = this.store.scan;
    if (!scan || !scan.pose) return;
    const ctx = this.ctx;
    const { x, y, theta } = scan.pose;
    const c = Math.cos(theta), s = Math.sin(theta);
    const size = Math.max(1.5, Math.min(4, this.view.scale * 0.02));
    ctx.fillStyle = COLORS.scan;
    for (let i = 0; i < scan.ranges_m.length; i++) {
      const r = scan.ranges_m[i];
      if (!(r > 0)) continue; // 0 or null: no return
      const bx = r * Math.cos(scan.thetas_rad[i]), by = r * Math.sin(scan.thetas_rad[i]);
      const [sx, sy] = this.toScreen(x + c * bx - s * by, y + s * bx + c * by);
      ctx.fillRect(sx - size / 2, sy - size / 2, size, size);
    }
  }

  drawRobot(p, color) {
    const ctx = this.ctx;
    const [sx, sy] = this.toScreen(p.x, p.y);
    const r = Math.max(7, ROBOT_RADIUS_M * this.view.scale);
    ctx.save();
    ctx.translate(sx, sy);
    ctx.rotate(-p.theta);
    ctx.fillStyle = color + "33";
    ctx.strokeStyle = color;
    ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(0, 0, r, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.fillStyle = color;
    ctx.beginPath(); ctx.moveTo(r * 1.5, 0); ctx.lineTo(r * 0.3, -r * 0.55); ctx.lineTo(r * 0.3, r * 0.55); ctx.closePath(); ctx.fill();
    ctx.restore();
  }

  drawGoal(goal, color, dashed = false) {
    if (!goal) return;
    const ctx = this.ctx;
    const [sx, sy] = this.toScreen(goal.x, goal.y);
    ctx.strokeStyle = color;
    ctx.fillStyle = color;
    ctx.lineWidth = 2;
    if (dashed) ctx.setLineDash([4, 3]);
    ctx.beginPath(); ctx.arc(sx, sy, 9, 0, 2 * Math.PI); ctx.stroke();
    ctx.beginPath(); ctx.arc(sx, sy, 3, 0, 2 * Math.PI); ctx.fill();
    if (goal.theta !== null && goal.theta !== undefined && Number.isFinite(goal.theta)) {
      const ex = sx + 26 * Math.cos(goal.theta), ey = sy - 26 * Math.sin(goal.theta);
      ctx.beginPath(); ctx.moveTo(sx, sy); ctx.lineTo(ex, ey); ctx.stroke();
      const a = Math.atan2(ey - sy, ex - sx);
      ctx.beginPath();
      ctx.moveTo(ex, ey);
      ctx.lineTo(ex - 8 * Math.cos(a - 0.45), ey - 8 * Math.sin(a - 0.45));
      ctx.lineTo(ex - 8 * Math.cos(a + 0.45), ey - 8 * Math.sin(a + 0.45));
      ctx.closePath(); ctx.fill();
    }
    ctx.setLineDash([]);
  }

  // The running mission's waypoints (reached ones filled) and the draft being placed.
  drawWaypoints() {
    const m = this.store.status && this.store.status.mission;
    const live = m && m.kind === "waypoints" && (m.state === "active" || m.state === "pending") ? m.waypoints || [] : [];
    this.drawWaypointList(live.map((w) => ({ ...w, done: w.reached === true })), "#2dd4bf");
    this.drawWaypointList(this.store.draft, "#e879f9", true);
  }

  // The goal guidance holds for while paused (the pose estimate was set), dashed.
  drawPausedGoal() {
    const st = this.store.status;
    const m = st && st.paused && st.mission;
    if (!m || m.state !== "active" || m.kind === "explore" || m.current === null || !m.waypoints) return;
    const wp = m.waypoints[m.current];
    if (wp) this.drawGoal({ x: wp.x, y: wp.y, theta: wp.theta }, COLORS.goal, true);
  }

  drawWaypointList(list, color, dashed = false) {
    if (!list.length) return;
    const ctx = this.ctx;
    ctx.strokeStyle = color;
    ctx.lineWidth = 1.5;
    ctx.setLineDash(dashed ? [5, 4] : []);
    ctx.beginPath();
    list.forEach((w, i) => {
      const [sx, sy] = this.toScreen(w.x, w.y);
      if (i === 0) ctx.moveTo(sx, sy); else ctx.lineTo(sx, sy);
    });
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.font = "bold 11px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    list.forEach((w, i) => {
      const [sx, sy] = this.toScreen(w.x, w.y);
      ctx.fillStyle = w.done ? color : COLORS.bg;
      ctx.strokeStyle = color;
      ctx.beginPath(); ctx.arc(sx, sy, 9, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      if (w.theta !== null && w.theta !== undefined && Number.isFinite(w.theta)) {
        ctx.beginPath(); ctx.moveTo(sx + 9 * Math.cos(w.theta), sy - 9 * Math.sin(w.theta));
        ctx.lineTo(sx + 20 * Math.cos(w.theta), sy - 20 * Math.sin(w.theta)); ctx.stroke();
      }
      ctx.fillStyle = w.done ? COLORS.bg : color;
      ctx.fillText(String(i + 1), sx, sy + 0.5);
    });
    ctx.textBaseline = "alphabetic";
  }

  drawGesture() {
    const g = this.gesture;
    if (!g || g.kind !== "aim") return;
    if (g.mode === "pose") this.drawRobot({ x: g.x, y: g.y, theta: g.theta ?? this.currentTheta() }, "#e879f9");
    else if (g.mode === "waypoints") this.drawGoal({ x: g.x, y: g.y, theta: g.theta }, "#e879f9", true);
    else this.drawGoal({ x: g.x, y: g.y, theta: g.theta }, COLORS.goal, true);
  }

  drawScaleBar(w, h) {
    const ctx = this.ctx;
    const len = niceStep(120 / this.view.scale);
    const px = len * this.view.scale;
    const x1 = w - 16, x0 = x1 - px, y = h - 18;
    ctx.fillStyle = COLORS.overlay;
    ctx.fillRect(x0 - 8, y - 22, px + 16, 28);
    ctx.strokeStyle = COLORS.text; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x0, y - 4); ctx.lineTo(x0, y); ctx.lineTo(x1, y); ctx.lineTo(x1, y - 4); ctx.stroke();
    ctx.fillStyle = COLORS.text; ctx.font = "12px system-ui, sans-serif"; ctx.textAlign = "center";
    ctx.fillText(len >= 1 ? `${len} m` : `${Math.round(len * 100)} cm`, (x0 + x1) / 2, y - 6);
  }
}

function niceStep(raw) {
  const p = 10 ** Math.floor(Math.log10(raw));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

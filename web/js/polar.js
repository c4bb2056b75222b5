// LIDAR polar plot: the latest scan in the robot frame, bot at the origin, forward (x) up,
// left (y) to the left. Redrawn once per scan, in the theme's colours.

import { cssVar } from "./theme.js";

const MAX_RANGE_M = 6; // RPLIDAR A1 range
const SHRINK_AFTER_SCANS = 16; // a smaller range must hold this long before the plot zooms in

/** @typedef {import("./protocol.js").ScanFrame} ScanFrame */

export class PolarPlot {
  /** @param {HTMLCanvasElement} canvas */
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));
    /** @type {ScanFrame|null} */
    this.scan = null;
    this.drawCount = 0;
    this.auto = true; // click toggles auto range / the sensor's full 6 m
    this.rangeM = MAX_RANGE_M;
    this.smaller = 0;
    canvas.addEventListener("click", () => { this.auto = !this.auto; this.rangeM = MAX_RANGE_M; this.draw(); });
    canvas.title = "click: auto range / full 6 m";
    new ResizeObserver(() => requestAnimationFrame(() => this.resize())).observe(canvas);
    this.resize();
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    this.canvas.width = Math.max(1, Math.round(this.canvas.clientWidth * dpr));
    this.canvas.height = Math.max(1, Math.round(this.canvas.clientHeight * dpr));
    this.draw();
  }

  /** @param {ScanFrame} scan */
  update(scan) {
    this.scan = scan;
    if (this.auto) this.autoRange(scan.ranges_m);
    requestAnimationFrame(() => this.draw());
  }

  // Whole metres holding 95 % of the returns; grows at once, shrinks only after a while.
  /** @param {Array<number|null>} ranges */
  autoRange(ranges) {
    const valid = ranges.filter((r) => r > 0).sort((a, b) => a - b);
    if (!valid.length) return;
    const p95 = valid[Math.min(valid.length - 1, Math.floor(valid.length * 0.95))];
    const target = Math.min(MAX_RANGE_M, Math.max(1, Math.ceil(p95 * 1.1)));
    if (target > this.rangeM) { this.rangeM = target; this.smaller = 0; }
    else if (target < this.rangeM) {
      this.smaller += 1;
      if (this.smaller >= SHRINK_AFTER_SCANS) { this.rangeM = target; this.smaller = 0; }
    } else this.smaller = 0;
  }

  draw() {
    this.drawCount += 1;
    const ctx = this.ctx;
    const dpr = this.canvas.width / Math.max(1, this.canvas.clientWidth);
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    if (Math.min(w, h) < 40) return; // hidden or folded: nothing to draw on
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = cssVar("--canvas-bg");
    ctx.fillRect(0, 0, w, h);
    const text = cssVar("--canvas-text");
    const cx = w / 2, cy = h / 2;
    const R = this.rangeM;
    const k = (Math.min(w, h) / 2 - 14) / R; // px per m

    // rings every metre, spokes every 30 degrees
    ctx.strokeStyle = cssVar("--canvas-ring");
    ctx.fillStyle = text;
    ctx.globalAlpha = 0.75;
    ctx.font = "10px system-ui, sans-serif";
    ctx.lineWidth = 1;
    const ring = R <= 2 ? 0.5 : 1;
    for (let r = ring; r <= R + 1e-9; r += ring) {
      ctx.beginPath(); ctx.arc(cx, cy, r * k, 0, 2 * Math.PI); ctx.stroke();
      ctx.fillText(`${r} m`, cx + 3, cy - r * k + 11);
    }
    for (let a = 0; a < 360; a += 30) {
      const t = (a * Math.PI) / 180;
      ctx.beginPath(); ctx.moveTo(cx, cy);
      ctx.lineTo(cx - Math.sin(t) * R * k, cy - Math.cos(t) * R * k);
      ctx.stroke();
    }
    ctx.globalAlpha = 0.9;
    ctx.textAlign = "center";
    ctx.fillText("0°", cx, 10);
    ctx.fillText("+90°", 18, cy - 4);
    ctx.fillText("−90°", w - 18, cy - 4);
    ctx.textAlign = "right";
    ctx.fillText(this.auto ? `auto ${R} m` : `${R} m`, w - 6, h - 6);
    ctx.textAlign = "left";
    ctx.globalAlpha = 1;

    const scan = this.scan;
    if (scan) {
      // filled "visible area" polygon, then the returns coloured by range
      ctx.beginPath();
      let started = false;
      for (let i = 0; i < scan.ranges_m.length; i++) {
        const r = scan.ranges_m[i];
        if (!(r > 0)) continue;
        const rr = Math.min(r, R);
        const x = cx - Math.sin(scan.thetas_rad[i]) * rr * k, y = cy - Math.cos(scan.thetas_rad[i]) * rr * k;
        if (!started) { ctx.moveTo(x, y); started = true; } else ctx.lineTo(x, y);
      }
      ctx.closePath();
      ctx.fillStyle = "rgba(56,189,248,0.08)";
      ctx.fill();
      for (let i = 0; i < scan.ranges_m.length; i++) {
        const r = scan.ranges_m[i];
        if (!(r > 0)) continue;
        if (r > R) continue;
        const x = cx - Math.sin(scan.thetas_rad[i]) * r * k, y = cy - Math.cos(scan.thetas_rad[i]) * r * k;
        ctx.fillStyle = `hsl(${Math.round(350 - 300 * Math.min(1, r / MAX_RANGE_M))}, 90%, 60%)`;
        ctx.fillRect(x - 1.5, y - 1.5, 3, 3);
      }
    }
    // the bot
    ctx.fillStyle = cssVar("--accent");
    ctx.beginPath(); ctx.moveTo(cx, cy - 9); ctx.lineTo(cx - 6, cy + 6); ctx.lineTo(cx + 6, cy + 6); ctx.closePath(); ctx.fill();
  }
}

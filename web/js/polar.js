// LIDAR polar plot: the latest scan in the robot frame, bot at the origin, forward (x) up,
// left (y) to the left. Redrawn once per scan.

const MAX_RANGE_M = 6; // RPLIDAR A1 range

export class PolarPlot {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.scan = null;
    this.drawCount = 0;
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    this.canvas.width = Math.max(1, Math.round(this.canvas.clientWidth * dpr));
    this.canvas.height = Math.max(1, Math.round(this.canvas.clientHeight * dpr));
    this.draw();
  }

  update(scan) {
    this.scan = scan;
    requestAnimationFrame(() => this.draw());
  }

  draw() {
    this.drawCount += 1;
    const ctx = this.ctx;
    const dpr = this.canvas.width / Math.max(1, this.canvas.clientWidth);
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#0d1118";
    ctx.fillRect(0, 0, w, h);
    const cx = w / 2, cy = h / 2;
    const k = (Math.min(w, h) / 2 - 14) / MAX_RANGE_M; // px per m

    // rings every metre, spokes every 30 degrees
    ctx.strokeStyle = "rgba(120,140,170,0.22)";
    ctx.fillStyle = "rgba(160,175,200,0.7)";
    ctx.font = "10px system-ui, sans-serif";
    ctx.lineWidth = 1;
    for (let r = 1; r <= MAX_RANGE_M; r++) {
      ctx.beginPath(); ctx.arc(cx, cy, r * k, 0, 2 * Math.PI); ctx.stroke();
      ctx.fillText(`${r} m`, cx + 3, cy - r * k + 11);
    }
    for (let a = 0; a < 360; a += 30) {
      const t = (a * Math.PI) / 180;
      ctx.beginPath(); ctx.moveTo(cx, cy);
      ctx.lineTo(cx - Math.sin(t) * MAX_RANGE_M * k, cy - Math.cos(t) * MAX_RANGE_M * k);
      ctx.stroke();
    }
    ctx.fillStyle = "rgba(160,175,200,0.9)";
    ctx.textAlign = "center";
    ctx.fillText("0°", cx, 10);
    ctx.fillText("+90°", 18, cy - 4);
    ctx.fillText("−90°", w - 18, cy - 4);
    ctx.textAlign = "left";

    const scan = this.scan;
    if (scan) {
      // filled "visible area" polygon, then the returns coloured by range
      ctx.beginPath();
      let started = false;
      for (let i = 0; i < scan.ranges.length; i++) {
        const r = scan.ranges[i];
        if (!(r > 0)) continue;
        const x = cx - Math.sin(scan.thetas[i]) * r * k, y = cy - Math.cos(scan.thetas[i]) * r * k;
        if (!started) { ctx.moveTo(x, y); started = true; } else ctx.lineTo(x, y);
      }
      ctx.closePath();
      ctx.fillStyle = "rgba(56,189,248,0.08)";
      ctx.fill();
      for (let i = 0; i < scan.ranges.length; i++) {
        const r = scan.ranges[i];
        if (!(r > 0)) continue;
        const x = cx - Math.sin(scan.thetas[i]) * r * k, y = cy - Math.cos(scan.thetas[i]) * r * k;
        ctx.fillStyle = `hsl(${Math.round(350 - 300 * Math.min(1, r / MAX_RANGE_M))}, 90%, 60%)`;
        ctx.fillRect(x - 1.5, y - 1.5, 3, 3);
      }
    }
    // the bot
    ctx.fillStyle = "#38bdf8";
    ctx.beginPath(); ctx.moveTo(cx, cy - 9); ctx.lineTo(cx - 6, cy + 6); ctx.lineTo(cx + 6, cy + 6); ctx.closePath(); ctx.fill();
  }
}

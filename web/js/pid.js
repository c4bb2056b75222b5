// PID panel: per-wheel setpoint vs measured speed (uPlot, from `wheels` frames), the seed's step
// tests (POST /api/motion) and gain/trim editing (GET/POST /api/pid).

import uPlot from "../vendor/uplot/uPlot.esm.js";
import { get, post, toast } from "./api.js";

const WINDOW_S = 10; // seconds of history shown
const MAX_POINTS = 4000;
const WHEELS = ["left", "right"];
const FIELDS = ["kp", "ki", "kd", "trim", "integral_limit"];

function makeChart(el) {
  const opts = {
    width: Math.max(200, el.clientWidth - 8),
    height: 180,
    pxAlign: 0,
    // x: seconds relative to the newest sample; v: never narrower than +-0.05 m/s around 0
    scales: {
      x: { time: false, range: [-WINDOW_S, 0] },
      v: { range: (u, lo, hi) => { const a = Math.min(lo ?? 0, -0.05), b = Math.max(hi ?? 0, 0.05), p = 0.08 * (b - a); return [a - p, b + p]; } },
      d: { range: [-1, 1] },
    },
    axes: [
      { stroke: "#7d8aa0", grid: { stroke: "rgba(120,140,170,0.12)" }, ticks: { stroke: "#263044" }, values: (u, v) => v.map((x) => `${+x.toFixed(1)} s`), label: "t − now" },
      { scale: "v", stroke: "#7d8aa0", grid: { stroke: "rgba(120,140,170,0.12)" }, ticks: { stroke: "#263044" }, label: "m/s", size: 50 },
      { scale: "d", side: 1, stroke: "#7d8aa0", grid: { show: false }, label: "duty", size: 44 },
    ],
    series: [
      { label: "t", value: (u, v) => (v == null ? "—" : `${v.toFixed(2)} s`) },
      { label: "setpoint", points: { show: false }, scale: "v", stroke: "#facc15", width: 1.5, value: (u, v) => (v == null ? "—" : v.toFixed(3)) },
      { label: "measured", points: { show: false }, scale: "v", stroke: "#38bdf8", width: 1.5, value: (u, v) => (v == null ? "—" : v.toFixed(3)) },
      { label: "duty", points: { show: false }, scale: "d", stroke: "rgba(244,63,94,0.9)", width: 1, value: (u, v) => (v == null ? "—" : v.toFixed(2)) },
    ],
    legend: { live: true },
    cursor: { drag: { x: false, y: false } },
  };
  return new uPlot(opts, [[], [], [], []], el);
}

export class PidPanel {
  constructor(root) {
    this.root = root;
    this.data = { t: [], sp: [[], []], meas: [[], []], cmd: [[], []] };
    this.charts = [makeChart(root.querySelector("#chart-left")), makeChart(root.querySelector("#chart-right"))];
    this.pending = false;
    this.samples = 0;
    this.form = root.querySelector("#gains");
    this.formTouched = false;
    // Resizing a chart inside the observer's callback would change what it observes (a
    // "ResizeObserver loop" error): resize on the next frame, and only when the width changed.
    this.widths = [0, 0];
    new ResizeObserver(() => requestAnimationFrame(() => this.resize())).observe(root.querySelector(".charts"));
    this.bind();
  }

  resize() {
    for (const [i, id] of ["#chart-left", "#chart-right"].entries()) {
      const width = Math.max(200, this.root.querySelector(id).clientWidth - 8);
      if (width !== this.widths[i]) {
        this.widths[i] = width;
        this.charts[i].setSize({ width, height: 180 });
      }
    }
  }

  bind() {
    this.root.querySelectorAll("[data-motion]").forEach((b) => b.addEventListener("click", () => this.step(b.dataset.motion)));
    this.form.addEventListener("input", () => { this.formTouched = true; });
    this.form.addEventListener("submit", (ev) => { ev.preventDefault(); this.apply(); });
    this.root.querySelector("#gains-reload").addEventListener("click", () => this.reload(true));
  }

  async step(kind) {
    const v = Number(this.root.querySelector("#step-speed").value) || 0.25;
    const w = Number(this.root.querySelector("#step-turn").value) || 1.5;
    const body = kind === "forward"
      ? { forward_m: 1.0, speed: v }
      : { turn_rad: (kind === "left" ? 1 : -1) * Math.PI / 2, speed: w };
    try {
      const r = await post("/api/motion", body);
      toast(`motion ${r && r.id !== undefined ? `#${r.id} ` : ""}${kind === "forward" ? "forward 1 m" : `turn ${kind === "left" ? "+" : "−"}90°`}`);
    } catch (err) {
      toast(`motion refused: ${err.detail || err.message}`, true);
    }
  }

  showMotion(m) {
    const el = this.root.querySelector("#motion-state");
    if (!m) { el.textContent = ""; return; }
    const pct = m.progress !== undefined && m.progress !== null ? ` ${Math.round(m.progress * 100)} %` : "";
    el.textContent = `#${m.id} ${m.kind} ${m.state}${pct}`;
  }

  setGains(gains, force = false) {
    if (gains && gains.gains !== undefined) gains = gains.gains; // {gains: {...}} or {left, right}
    if (!gains || !gains.left || (this.formTouched && !force)) return;
    for (const w of WHEELS) for (const f of FIELDS) {
      const input = this.form.elements[`${w}.${f}`];
      const v = gains[w] ? gains[w][f] : undefined;
      if (input && typeof v === "number") input.value = String(Number(v.toPrecision(6)));
    }
    this.formTouched = false;
  }

  async reload(force) {
    try { this.setGains(await get("/api/pid"), force); } catch (err) { toast(`PID gains: ${err.detail || err.message}`, true); }
  }

  async apply() {
    const body = {};
    for (const w of WHEELS) {
      body[w] = {};
      for (const f of FIELDS) {
        const v = Number(this.form.elements[`${w}.${f}`].value);
        if (!Number.isFinite(v)) { toast(`${w} ${f} is not a number`, true); return; }
        body[w][f] = v;
      }
    }
    try {
      const r = await post("/api/pid", body);
      this.formTouched = false;
      if (r && r.left) this.setGains(r, true);
      toast("PID gains sent");
    } catch (err) {
      toast(`PID gains refused: ${err.detail || err.message}`, true);
    }
  }

  addSamples(samples) {
    const d = this.data;
    for (const s of samples) {
      if (d.t.length && s[0] < d.t[d.t.length - 1] - 1) this.clear(); // sim restarted
      d.t.push(s[0]);
      d.sp[0].push(s[1]); d.sp[1].push(s[2]);
      d.meas[0].push(s[3]); d.meas[1].push(s[4]);
      d.cmd[0].push(s[5]); d.cmd[1].push(s[6]);
    }
    this.samples += samples.length;
    const tEnd = d.t[d.t.length - 1];
    let cut = 0;
    while (cut < d.t.length && (d.t[cut] < tEnd - WINDOW_S || d.t.length - cut > MAX_POINTS)) cut++;
    if (cut > 0) {
      d.t.splice(0, cut);
      for (const k of ["sp", "meas", "cmd"]) for (const i of [0, 1]) d[k][i].splice(0, cut);
    }
    if (!this.pending) {
      this.pending = true;
      requestAnimationFrame(() => { this.pending = false; this.redraw(); });
    }
  }

  clear() {
    this.data = { t: [], sp: [[], []], meas: [[], []], cmd: [[], []] };
  }

  redraw() {
    const d = this.data;
    const tEnd = d.t.length ? d.t[d.t.length - 1] : 0;
    const x = d.t.map((t) => t - tEnd);
    for (const i of [0, 1]) this.charts[i].setData([x, d.sp[i], d.meas[i], d.cmd[i]]);
  }
}

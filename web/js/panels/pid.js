// PID panel: per-wheel setpoint vs measured speed (uPlot, from `wheels` frames), the seed's step
// tests (POST /api/motion) and gain/trim editing (GET/POST /api/pid).

import uPlot from "../../vendor/uplot/uPlot.esm.js";
import { errorText, get, post, toast } from "../api.js";
import { find } from "../dom.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").WheelTelemetry} WheelTelemetry */
/** @typedef {import("../protocol.js").MotionStatus} MotionStatus */
/** @typedef {import("../protocol.js").WheelGains} WheelGains */
/** @typedef {{left: WheelGains|null, right: WheelGains|null}} Gains both wheels' (PidGains, or GET /api/pid) */

const WINDOW_S = 10; // seconds of history shown
const MAX_POINTS = 4000;
const WHEELS = ["left", "right"];
const FIELDS = ["kp", "ki", "kd", "trim", "integral_limit"];

/** @param {HTMLElement} el */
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
  /** @param {HTMLElement} root */
  constructor(root) {
    this.root = root;
    this.data = { t: [], sp: [[], []], meas: [[], []], cmd: [[], []] };
    this.charts = [makeChart(find(root, "#chart-left")), makeChart(find(root, "#chart-right"))];
    this.pending = false;
    this.samples = 0;
    /** @type {HTMLFormElement} */
    this.form = find(root, "#gains");
    this.formTouched = false;
    // Resizing a chart inside the observer's callback would change what it observes (a
    // "ResizeObserver loop" error): resize on the next frame, and only when the width changed.
    this.widths = [0, 0];
    new ResizeObserver(() => requestAnimationFrame(() => this.resize())).observe(find(root, ".charts"));
    this.bind();
  }

  resize() {
    for (const [i, id] of ["#chart-left", "#chart-right"].entries()) {
      const width = Math.max(200, find(this.root, id).clientWidth - 8);
      if (width !== this.widths[i]) {
        this.widths[i] = width;
        this.charts[i].setSize({ width, height: 180 });
      }
    }
  }

  bind() {
    this.root.querySelectorAll("[data-motion]").forEach((b) => {
      const button = /** @type {HTMLElement} */ (b);
      button.addEventListener("click", () => this.step(button.dataset.motion));
    });
    this.form.addEventListener("input", () => { this.formTouched = true; });
    this.form.addEventListener("submit", (ev) => { ev.preventDefault(); this.apply(); });
    find(this.root, "#gains-reload").addEventListener("click", () => this.reload(true));
  }

  /** @param {string} kind "forward", "left" or "right" */
  async step(kind) {
    const v = Number(find(this.root, "#step-speed", HTMLInputElement).value) || 0.25;
    const w = Number(find(this.root, "#step-turn", HTMLInputElement).value) || 1.5;
    const body = kind === "forward"
      ? { forward_m: 1.0, speed: v }
      : { turn_rad: (kind === "left" ? 1 : -1) * Math.PI / 2, speed: w };
    try {
      const r = await post("/api/motion", body);
      toast(`motion ${r && r.id !== undefined ? `#${r.id} ` : ""}${kind === "forward" ? "forward 1 m" : `turn ${kind === "left" ? "+" : "−"}90°`}`);
    } catch (err) {
      toast(`motion refused: ${errorText(err)}`, true);
    }
  }

  /** @param {MotionStatus} m */
  showMotion(m) {
    const el = find(this.root, "#motion-state");
    const pct = m.progress !== null ? ` ${Math.round(m.progress * 100)} %` : "";
    el.textContent = `#${m.id} ${m.kind} ${m.state}${pct}`;
  }

  /** @param {Gains} gains @param {boolean} [force] even when the user is editing */
  setGains(gains, force = false) {
    if (!gains.left || !gains.right || (this.formTouched && !force)) return;
    for (const w of WHEELS) for (const f of FIELDS) {
      const input = this.input(`${w}.${f}`);
      const v = gains[w] ? gains[w][f] : undefined;
      if (input && typeof v === "number") input.value = String(Number(v.toPrecision(6)));
    }
    this.formTouched = false;
  }

  /** @param {string} name @returns {HTMLInputElement} */
  input(name) {
    return /** @type {HTMLInputElement} */ (this.form.elements.namedItem(name));
  }

  /** @param {boolean} force */
  async reload(force) {
    try { this.setGains(await get("/api/pid"), force); } catch (err) { toast(`PID gains: ${errorText(err)}`, true); }
  }

  async apply() {
    const body = {};
    for (const w of WHEELS) {
      body[w] = {};
      for (const f of FIELDS) {
        const v = Number(this.input(`${w}.${f}`).value);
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
      toast(`PID gains refused: ${errorText(err)}`, true);
    }
  }

  /** @param {WheelTelemetry[]} samples */
  addSamples(samples) {
    const d = this.data;
    for (const s of samples) {
      if (d.t.length && s.t < d.t[d.t.length - 1] - 1) this.clear(); // sim restarted
      d.t.push(s.t);
      for (const i of [0, 1]) {
        d.sp[i].push(s.setpoint_m_s[i]);
        d.meas[i].push(s.measured_m_s[i]);
        d.cmd[i].push(s.duty[i]);
      }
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

/** @param {PidPanel} panel @returns {FrameHandlers} */
export function pidHandlers(panel) {
  return {
    wheels: (m) => panel.addSamples(m.samples),
    pid: (m) => panel.setGains(m.gains),
    motion: (m) => panel.showMotion(m.motion),
  };
}

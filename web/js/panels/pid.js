// PID panel, live: per wheel the setpoint, the measured speed and the duty, and the body's speed
// and turn rate (from the wheels and the track), from `wheels` frames (every control tick), over
// a chosen window of up to 60 s of the last 120 s kept; Hold stops the scrolling while the data
// keeps coming. The seed's motion tests (POST /api/motion) and gain/trim editing (GET/POST
// /api/pid).

import { errorText, toast } from "../api.js";
import { getPid, postMotion, postPid } from "../rest.js";
import { Chart } from "../charts.js";
import { find } from "../dom.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").WheelTelemetry} WheelTelemetry */
/** @typedef {import("../protocol.js").MotionStatus} MotionStatus */
/** @typedef {import("../protocol.js").WheelGains} WheelGains */
/** @typedef {{left: WheelGains|null, right: WheelGains|null}} Gains both wheels' (PidGains, or GET /api/pid) */

const KEEP_S = 120; // seconds of samples kept
const WHEELS = ["left", "right"];
const FIELDS = ["kp", "ki", "kd", "trim", "integral_limit"];
const DEFAULT_TRACK_M = 0.08; // the MaeBot's, until ODOMETRY_STATUS tells

/** The never-narrower-than ±`min` range of a speed axis. @param {number} min */
const symmetricAtLeast = (min) => (/** @type {any} */ _u, /** @type {number|null} */ lo, /** @type {number|null} */ hi) => {
  const a = Math.min(lo ?? 0, -min), b = Math.max(hi ?? 0, min), pad = 0.08 * (b - a);
  return [a - pad, b + pad];
};

export class PidPanel {
  /**
   * @param {HTMLElement} root
   * @param {() => number|null} track the track in force (ODOMETRY_STATUS), m
   */
  constructor(root, track) {
    this.root = root;
    this.track = track;
    this.data = { t: [], sp: [[], []], meas: [[], []], duty: [[], []] };
    this.windowS = Number(find(root, "#pid-window", HTMLSelectElement).value) || 30;
    this.held = false;
    const xRange = () => [-this.windowS, 0];
    const wheel = (/** @type {string} */ id) => new Chart(find(root, id), {
      xLabel: "t − now (s)",
      scales: { x: { time: false, range: xRange }, v: { range: symmetricAtLeast(0.05) }, d: { range: [-1, 1] } },
      axes: [{ scale: "v", label: "m/s", digits: 2 }, { scale: "d", label: "duty", side: 1, digits: 1 }],
      series: [
        { label: "setpoint (m/s)", color: "--goal", scale: "v" },
        { label: "measured (m/s)", color: "--slam", scale: "v" },
        { label: "duty", color: "--scan", scale: "d", width: 1 },
      ],
    });
    this.charts = [wheel("#chart-left"), wheel("#chart-right")];
    this.body = new Chart(find(root, "#chart-body"), {
      xLabel: "t − now (s)",
      scales: { x: { time: false, range: xRange }, v: { range: symmetricAtLeast(0.05) }, w: { range: symmetricAtLeast(0.5) } },
      axes: [{ scale: "v", label: "m/s", digits: 2 }, { scale: "w", label: "rad/s", side: 1, digits: 1 }],
      series: [
        { label: "v measured (m/s)", color: "--slam", scale: "v" },
        { label: "ω measured (rad/s)", color: "--path", scale: "w" },
        { label: "ω setpoint (rad/s)", color: "--goal", scale: "w", dash: [6, 4] },
      ],
    });
    this.pending = false;
    this.samples = 0;
    /** @type {HTMLFormElement} */
    this.form = find(root, "#gains");
    this.formTouched = false;
    new ResizeObserver(() => requestAnimationFrame(() => this.resize())).observe(find(root, ".charts"));
    this.bind();
  }

  resize() {
    for (const c of [...this.charts, this.body]) c.resize();
  }

  bind() {
    this.root.querySelectorAll("[data-motion]").forEach((b) => {
      const button = /** @type {HTMLElement} */ (b);
      button.addEventListener("click", () => this.step(button.dataset.motion));
    });
    this.form.addEventListener("input", () => { this.formTouched = true; });
    this.form.addEventListener("submit", (ev) => { ev.preventDefault(); this.apply(); });
    find(this.root, "#gains-reload").addEventListener("click", () => this.reload(true));
    find(this.root, "#pid-window", HTMLSelectElement).addEventListener("change", (ev) => {
      this.windowS = Number(/** @type {HTMLSelectElement} */ (ev.target).value) || 30;
      this.redraw();
    });
    find(this.root, "#pid-hold").addEventListener("click", () => this.setHold(!this.held));
  }

  /** @param {boolean} on */
  setHold(on) {
    this.held = on;
    const b = find(this.root, "#pid-hold");
    b.classList.toggle("active", on);
    b.textContent = on ? "Held" : "Hold";
    if (!on) this.redraw();
  }

  /** @param {string} kind "forward", "left" or "right" */
  async step(kind) {
    const v = Number(find(this.root, "#step-speed", HTMLInputElement).value) || 0.25;
    const w = Number(find(this.root, "#step-turn", HTMLInputElement).value) || 1.5;
    const body = kind === "forward"
      ? { forward_m: 1.0, speed: v }
      : { turn_rad: (kind === "left" ? 1 : -1) * Math.PI / 2, speed: w };
    try {
      const r = await postMotion(body);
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
    try { this.setGains(await getPid(), force); } catch (err) { toast(`PID gains: ${errorText(err)}`, true); }
  }

  async apply() {
    const body = /** @type {import("../rest.js").PidCreate} */ (/** @type {unknown} */ ({}));
    for (const w of WHEELS) {
      body[w] = {};
      for (const f of FIELDS) {
        const v = Number(this.input(`${w}.${f}`).value);
        if (!Number.isFinite(v)) { toast(`${w} ${f} is not a number`, true); return; }
        body[w][f] = v;
      }
    }
    try {
      const r = await postPid(body);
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
        d.duty[i].push(s.duty[i]);
      }
    }
    this.samples += samples.length;
    const tEnd = d.t[d.t.length - 1];
    let cut = 0;
    while (cut < d.t.length && d.t[cut] < tEnd - KEEP_S) cut++;
    if (cut > 0) {
      d.t.splice(0, cut);
      for (const k of ["sp", "meas", "duty"]) for (const i of [0, 1]) d[k][i].splice(0, cut);
    }
    if (!this.pending && !this.held) {
      this.pending = true;
      requestAnimationFrame(() => { this.pending = false; this.redraw(); });
    }
  }

  clear() {
    this.data = { t: [], sp: [[], []], meas: [[], []], duty: [[], []] };
  }

  /** The samples of the window, x relative to the newest. */
  redraw() {
    const d = this.data;
    if (this.held || !this.root.offsetParent) return; // held, or the view is not shown
    const tEnd = d.t.length ? d.t[d.t.length - 1] : 0;
    let first = 0;
    while (first < d.t.length && d.t[first] < tEnd - this.windowS) first++;
    const x = d.t.slice(first).map((t) => t - tEnd);
    const part = (/** @type {number[]} */ a) => a.slice(first);
    for (const i of [0, 1]) this.charts[i].setData([x, part(d.sp[i]), part(d.meas[i]), part(d.duty[i])]);
    const track = this.track() || DEFAULT_TRACK_M;
    const [ml, mr] = [part(d.meas[0]), part(d.meas[1])];
    const [sl, sr] = [part(d.sp[0]), part(d.sp[1])];
    this.body.setData([
      x,
      ml.map((l, k) => (l + mr[k]) / 2),
      ml.map((l, k) => (mr[k] - l) / track),
      sl.map((l, k) => (sr[k] - l) / track),
    ]);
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

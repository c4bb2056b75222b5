// Calibration view, UMBmark and the gyro: run UMBmark (n clockwise then n counter-clockwise
// squares) as a job with its progress (POST /api/workbench/umbmark), the end-point scatter
// before and after calibration (the seed's Fig. 5), the ε_θ table (its Fig. 6), the factors
// c_L, c_R and the track applied on request, then the same squares again to see the scatter
// shrink. The gyro bias with its uncertainty, and the gyrodometry threshold procedure with its
// proposal applied on request (POST /api/calibration).

import { errorText, toast } from "../api.js";
import { tickFormatter } from "../charts.js";
import { confirmAction } from "../dialog.js";
import { el, find } from "../dom.js";
import { cancelCurrent, describeJob, followJob } from "../jobs.js";
import * as rest from "../rest.js";
import { cssVar } from "../theme.js";
import { fixed, table } from "./workbench.js";

/** @typedef {import("../jobs.js").Job} Job */
/** @typedef {import("../protocol.js").OdometryStatus} OdometryStatus */

const SVG = "http://www.w3.org/2000/svg";
const DEG = 180 / Math.PI;
const LEGEND_H = 36; // px below the plot for the key

/** @param {string} tag @param {Record<string, string|number>} attrs */
function svg(tag, attrs) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
  return node;
}

/**
 * Round tick values from -`reach` to `reach`, zero included: a step of 1, 2 or 5 × 10^k giving
 * at most `most` ticks a side. @param {number} reach @param {number} [most] @returns {number[]}
 */
export function axisTicks(reach, most = 4) {
  if (!(reach > 0) || !Number.isFinite(reach)) return [0];
  const raw = reach / most;
  const p = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * p).find((x) => x >= raw * (1 - 1e-9)) || 10 * p;
  const n = Math.floor(reach / step + 1e-9);
  const out = [];
  for (let i = -n; i <= n; i++) out.push(Number((i * step).toPrecision(12)));
  return out;
}

/**
 * The return-error scatter: each run's ε (x, y) in the start frame, CW and CCW, before (filled)
 * and after (rings), the clusters' centres (crosses), on equal axes through the origin.
 * @param {SVGSVGElement} box @param {any} panel a CalibrationPanel
 */
export function drawScatter(box, panel) {
  const size = 340, pad = 34;
  /** @type {Array<{x: number, y: number, dir: string, phase: string}>} */
  const points = [];
  for (const set of [panel.before, panel.after]) {
    if (!set) continue;
    for (const [dir, key] of [["cw", "cw_error_m"], ["ccw", "ccw_error_m"]]) {
      for (const [x, y] of set[key]) points.push({ x, y, dir, phase: set.phase });
    }
  }
  const reach = Math.max(0.01, ...points.map((p) => Math.max(Math.abs(p.x), Math.abs(p.y)))) * 1.15;
  const scale = (size / 2 - pad) / reach;
  const px = (/** @type {number} */ x) => size / 2 + x * scale;
  const py = (/** @type {number} */ y) => size / 2 - y * scale;
  const dim = cssVar("--dim"), grid = cssVar("--canvas-grid");
  const colour = { cw: cssVar("--slam"), ccw: cssVar("--scan") };
  box.setAttribute("viewBox", `0 0 ${size} ${size + LEGEND_H}`);
  const nodes = [
    svg("line", { x1: pad / 2, y1: size / 2, x2: size - pad / 2, y2: size / 2, stroke: grid }),
    svg("line", { x1: size / 2, y1: pad / 2, x2: size / 2, y2: size - pad / 2, stroke: grid }),
  ];
  const label = (/** @type {string} */ text, /** @type {number} */ x, /** @type {number} */ y, /** @type {string} */ anchor) => {
    const t = svg("text", { x, y, fill: dim, "font-size": 11, "text-anchor": anchor });
    t.textContent = text;
    return t;
  };
  // ticks in cm on both axes (the same on each: equal axes), with faint grid lines
  const ticksCm = axisTicks((reach * 100) / 1.15);
  const texts = tickFormatter(0)(null, ticksCm);
  ticksCm.forEach((v, i) => {
    if (v === 0) return;
    const x = px(v / 100), y = py(v / 100);
    nodes.push(
      svg("line", { x1: x, y1: pad / 2, x2: x, y2: size - pad / 2, stroke: grid, "stroke-opacity": 0.45, "stroke-dasharray": "2 3" }),
      svg("line", { x1: pad / 2, y1: y, x2: size - pad / 2, y2: y, stroke: grid, "stroke-opacity": 0.45, "stroke-dasharray": "2 3" }),
      svg("line", { x1: x, y1: size / 2 - 3, x2: x, y2: size / 2 + 3, stroke: dim }),
      svg("line", { x1: size / 2 - 3, y1: y, x2: size / 2 + 3, y2: y, stroke: dim }),
    );
    const tx = label(texts[i], x, size / 2 + 14, "middle");
    tx.dataset.tickX = String(v);
    const ty = label(texts[i], size / 2 - 6, y + 4, "end");
    ty.dataset.tickY = String(v);
    nodes.push(tx, ty);
  });
  nodes.push(label("ε_y (cm)", size / 2 + 6, pad / 2 + 4, "start"), label("ε_x (cm) →", size - 4, size / 2 + 28, "end"));
  for (const p of points) {
    const c = colour[/** @type {"cw"|"ccw"} */ (p.dir)];
    const after = p.phase === "after";
    nodes.push(svg("circle", {
      cx: px(p.x), cy: py(p.y), r: after ? 5 : 4, fill: after ? "none" : c, stroke: c, "stroke-width": after ? 2 : 1,
      "data-point": `${p.phase}-${p.dir}`,
    }));
  }
  for (const set of [panel.before, panel.after]) {
    if (!set) continue;
    for (const dir of ["cw", "ccw"]) {
      const [x, y] = set.errors[`${dir}_m`];
      const c = colour[/** @type {"cw"|"ccw"} */ (dir)];
      const d = 6;
      nodes.push(svg("path", { d: `M${px(x) - d},${py(y) - d}L${px(x) + d},${py(y) + d}M${px(x) - d},${py(y) + d}L${px(x) + d},${py(y) - d}`, stroke: c, "stroke-width": set.phase === "after" ? 1 : 2, "stroke-dasharray": set.phase === "after" ? "2 2" : "" }));
    }
  }
  const key = (/** @type {string} */ text, /** @type {number} */ x, /** @type {number} */ y, /** @type {string} */ c, /** @type {boolean} */ ring) => [
    svg("circle", { cx: x, cy: y - 4, r: 4, fill: ring ? "none" : c, stroke: c, "stroke-width": ring ? 2 : 1 }),
    label(text, x + 10, y, "start"),
  ];
  const k0 = size + 14, k1 = size + 30;
  nodes.push(...key("CW before", 12, k0, colour.cw, false), ...key("CCW before", 12, k1, colour.ccw, false));
  if (panel.after) nodes.push(...key("CW after", 180, k0, colour.cw, true), ...key("CCW after", 180, k1, colour.ccw, true));
  box.replaceChildren(...nodes);
}

export class UmbmarkPanel {
  /** @param {HTMLElement} root @param {() => OdometryStatus|null} status the ODOMETRY_STATUS in force */
  constructor(root, status) {
    this.root = root;
    this.status = status;
    /** @type {any} the last CalibrationPanel */
    this.panel = null;
    find(root, "#umb-run").addEventListener("click", () => this.run(() => rest.startUmbmark({
      runs: Number(find(root, "#umb-runs", HTMLInputElement).value) || 2,
      side_m: Number(find(root, "#umb-side", HTMLInputElement).value) || 1.0,
    })));
    find(root, "#umb-after").addEventListener("click", () => this.run(rest.startUmbmarkAfter));
    find(root, "#umb-apply").addEventListener("click", () => this.apply());
    find(root, "#umb-cancel").addEventListener("click", () => cancelCurrent().catch((err) => toast(`cancel: ${errorText(err)}`, true)));
  }

  /** @param {Job} job */
  showJob(job) {
    const bar = find(this.root, "#umb-progress", HTMLProgressElement);
    if (job.progress === null) bar.removeAttribute("value"); else bar.value = job.progress;
    find(this.root, "#umb-job").textContent = describeJob(job);
    find(this.root, "#umb-cancel", HTMLButtonElement).disabled = job.state !== "running";
  }

  /** @param {() => Promise<Object<string, any>>} start */
  async run(start) {
    const job = await followJob(start, (j) => this.showJob(j), "UMBmark");
    if (job) this.show(job.result);
  }

  /** @param {any} panel a CalibrationPanel */
  show(panel) {
    this.panel = panel;
    drawScatter(/** @type {SVGSVGElement} */ (/** @type {unknown} */ (find(this.root, "#umb-scatter", Element))), panel);
    find(this.root, "#umb-apply", HTMLButtonElement).disabled = false;
    find(this.root, "#umb-after", HTMLButtonElement).disabled = false;
    const r = panel.result;
    const [cl, cr, track] = panel.before.factors;
    const emax = (/** @type {any} */ set) => (set ? Math.max(set.errors.r_cw_m, set.errors.r_ccw_m) : null);
    const factors = table(["", "in force", "UMBmark"], [
      ["c_L", fixed(cl, 6), fixed(r.c_left, 6)],
      ["c_R", fixed(cr, 6), fixed(r.c_right, 6)],
      ["track (mm)", fixed(track, 2, 1000), fixed(r.track_m, 2, 1000)],
      ["E_d", "", fixed(r.e_d, 6)],
      ["E_b", "", fixed(r.e_b, 6)],
    ], { "data-umbmark": "factors" });
    const errors = table(["", "before", "after"], [
      ["E_max,syst (mm)", fixed(emax(panel.before), 1, 1000), fixed(emax(panel.after), 1, 1000)],
      ["CW centre (mm)", centre(panel.before, "cw"), centre(panel.after, "cw")],
      ["CCW centre (mm)", centre(panel.before, "ccw"), centre(panel.after, "ccw")],
      ["improvement", "", panel.improvement ? `${fixed(panel.improvement, 1)}×` : "—"],
    ], { "data-umbmark": "errors" });
    const n = Math.max(0, ...panel.angular_errors.map((/** @type {any} */ a) => a.theta_rad.length));
    const runs = Array.from({ length: n }, (_, k) => `run ${k + 1}`);
    const theta = table(["ε_θ (°)", ...runs, "mean", "std"], panel.angular_errors.map((/** @type {any} */ a) => [
      `${a.phase} ${a.direction.toUpperCase()}`,
      ...runs.map((_, k) => fixed(a.theta_rad[k], 2, DEG)),
      fixed(a.mean_rad, 2, DEG),
      fixed(a.std_rad, 2, DEG),
    ]), { "data-umbmark": "theta" });
    find(this.root, "#umb-figures").replaceChildren(
      el("h3", {}, ["factors"]), factors, el("h3", {}, ["return errors"]), errors, el("h3", {}, ["heading errors ε_θ = Δθ_true − Δθ_odometry"]), theta,
    );
  }

  async apply() {
    if (!this.panel) return;
    const r = this.panel.result;
    const ok = await confirmAction({
      title: "Apply the UMBmark factors?",
      body: `c_L ${fixed(r.c_left, 6)}, c_R ${fixed(r.c_right, 6)}, track ${fixed(r.track_m, 5)} m.\n\nThe bot's odometry uses them from its next update; "Measure after" drives the same squares again to check them.`,
      ok: "Apply",
    });
    if (!ok) return;
    try {
      await rest.applyUmbmark();
      toast("UMBmark factors in force");
    } catch (err) {
      toast(`factors refused: ${errorText(err)}`, true);
    }
  }
}

/** "12.3, −4.5" @param {any} set @param {string} dir */
function centre(set, dir) {
  if (!set) return "—";
  const [x, y] = set.errors[`${dir}_m`];
  return `${fixed(x, 1, 1000)}, ${fixed(y, 1, 1000)}`;
}

export class GyroPanel {
  /** @param {HTMLElement} root @param {() => OdometryStatus|null} status the ODOMETRY_STATUS in force */
  constructor(root, status) {
    this.root = root;
    this.status = status;
    /** @type {any} */
    this.report = null;
    find(root, "#gyro-bias-run").addEventListener("click", () => this.bias());
    find(root, "#gyro-thr-run").addEventListener("click", () => this.threshold());
    find(root, "#gyro-thr-apply").addEventListener("click", () => this.applyThreshold());
  }

  /** @param {Job} job */
  showJob(job) {
    find(this.root, "#gyro-job").textContent = describeJob(job);
  }

  async bias() {
    const duration_s = Number(find(this.root, "#gyro-duration", HTMLInputElement).value) || 5;
    const job = await this.job(() => rest.startGyroBias({ duration_s }));
    if (!job) return;
    const b = job.result;
    find(this.root, "#gyro-bias").replaceChildren(table(["gyro bias", ""], [
      ["mean (°/s)", `${fixed(b.mean_rad_s, 4, DEG)} ± ${fixed(b.ci95_rad_s, 4, DEG)} (95 %)`],
      ["noise σ (°/s)", fixed(b.std_rad_s, 4, DEG)],
      ["standard error (°/s)", fixed(b.stderr_rad_s, 5, DEG)],
      ["drift (°/s²)", fixed(b.drift_rad_s2, 6, DEG)],
      ["the bot's own (°/s)", b.onboard_rad_s === null ? "—" : `${fixed(b.onboard_rad_s, 4, DEG)} (differs by ${fixed(b.onboard_difference_rad_s, 4, DEG)})`],
      ["uncorrected heading drift", `${fixed(b.heading_drift_deg_per_min, 2)}°/min`],
      ["samples", `${b.samples} over ${fixed(b.duration_s, 1)} s`],
    ], { "data-gyro": "bias" }));
  }

  async threshold() {
    const job = await this.job(rest.startGyroThreshold);
    if (!job) return;
    const r = job.result;
    this.report = r;
    find(this.root, "#gyro-thr-apply", HTMLButtonElement).disabled = false;
    find(this.root, "#gyro-threshold").replaceChildren(table(["|Δθ_wheel − Δθ_gyro|", ""], [
      ["median / 95 % / 99 % / 99.9 % (°)", [r.p50_rad, r.p95_rad, r.p99_rad, r.p999_rad].map((v) => fixed(v, 3, DEG)).join(" / ")],
      ["largest (°)", fixed(r.max_rad, 3, DEG)],
      ["threshold in force → proposed (°)", `${fixed(r.current_threshold_rad, 3, DEG)} → ${fixed(r.proposed_threshold_rad, 3, DEG)}`],
      ["gyro takes over (in force → proposed)", `${fixed(r.switch_share_current * 100, 1)} % → ${fixed(r.switch_share_proposed * 100, 1)} %`],
      ["updates (moving)", `${r.samples} (${r.moving_samples})`],
    ], { "data-gyro": "threshold" }));
  }

  /** @param {() => Promise<Object<string, any>>} start @returns {Promise<Job|null>} */
  job(start) {
    return followJob(start, (j) => this.showJob(j), "gyro");
  }

  async applyThreshold() {
    const r = this.report, s = this.status();
    if (!r || !s) { toast("no ODOMETRY_STATUS yet", true); return; }
    const ok = await confirmAction({
      title: "Apply the proposed gyrodometry threshold?",
      body: `${fixed(r.proposed_threshold_rad, 3, DEG)}° (now ${fixed(r.current_threshold_rad, 3, DEG)}°); gyrodometry stays ${s.gyrodometry_enabled ? "on" : "off"}.`,
      ok: "Apply",
    });
    if (!ok) return;
    try {
      await rest.postCalibration({ gyro_threshold_rad: r.proposed_threshold_rad, gyrodometry_enabled: s.gyrodometry_enabled });
      toast("gyrodometry threshold sent");
    } catch (err) {
      toast(`threshold refused: ${errorText(err)}`, true);
    }
  }
}

// Workbench view, recorded runs: a true step (wheel-speed setpoint, no ramp) or a motion test
// (forward 1 m, turn ±90°) as a job on the server (POST /api/workbench/step | motion), the kept
// runs, one run per wheel overlaid with the runs ticked in the list (by default the previous one
// of its kind: before / after a gain change), its metrics table per wheel (rise 10–90 %,
// overshoot, 2 % settling, steady-state error; forward drift, turn error) and its CSV. And the tuning assistant: identify both wheels,
// propose gains, the predicted step with the current and the proposed gains beside the measured
// one, applied only when asked (POST /api/workbench/tuning, .../apply).

import { errorText, toast } from "../api.js";
import { Chart } from "../charts.js";
import { confirmAction } from "../dialog.js";
import { el, find } from "../dom.js";
import { cancelCurrent, describeJob, followJob } from "../jobs.js";
import * as rest from "../rest.js";

/** @typedef {import("../jobs.js").Job} Job */
/** @typedef {import("../rest.js").StepCreate} StepCreate */
/** @typedef {import("../rest.js").MotionCreate} MotionCreate */
/** @typedef {import("../rest.js").TuningCreate} TuningCreate */

const WHEELS = ["left", "right"];
const DEG = 180 / Math.PI;

/** @param {number|null|undefined} v @param {number} n @param {number} [scale] */
export const fixed = (v, n, scale = 1) => (typeof v === "number" && Number.isFinite(v) ? (v * scale).toFixed(n) : "—");

/** A table of rows [label, ...cells]. @param {string[]} head @param {Array<Array<string>>} rows @param {Record<string, string>} [attrs] */
export function table(head, rows, attrs = {}) {
  return el("table", { class: "figures", ...attrs }, [
    el("thead", {}, [el("tr", {}, head.map((h) => el("th", {}, [h])))]),
    el("tbody", {}, rows.map((r) => el("tr", {}, r.map((c, i) => el(i ? "td" : "th", i ? { class: "num" } : {}, [c]))))),
  ]);
}

/** The step figures of one wheel's metrics (null: none) as table cells. @param {any} m */
const stepCells = (m) => (m
  ? [fixed(m.rise_time_s, 0, 1000), fixed(m.delay_time_s, 0, 1000), fixed(m.overshoot_pct, 1), m.settling_time_s === null ? "never" : fixed(m.settling_time_s, 0, 1000), fixed(m.steady_state_error, 1, 1000), fixed(m.final, 3)]
  : ["—", "—", "—", "—", "—", "—"]);
const STEP_ROWS = ["rise 10–90 % (ms)", "delay 50 % (ms)", "overshoot (%)", "settling 2 % (ms)", "steady-state error (mm/s)", "final (m/s)"];

/** Colours of the runs overlaid (dashed), in the order they were picked. */
const OVERLAY_COLOURS = ["--odom", "--truth", "--path", "--scan"];
/** Runs overlaid on the one shown at most (one colour each). */
export const MAX_OVERLAYS = OVERLAY_COLOURS.length;

/** The series of a wheel's chart: setpoint, measured, then each overlaid run's measured, dashed. @param {number[]} overlaid run ids */
function speedSeries(overlaid) {
  return [
    { label: "setpoint", color: "--goal", scale: "v" },
    { label: "measured", color: "--slam", scale: "v" },
    ...overlaid.map((id, i) => ({ label: `#${id} measured`, color: OVERLAY_COLOURS[i], scale: "v", dash: [6, 4] })),
  ];
}

/** A chart of one wheel's speed. @param {HTMLElement} box */
function speedChart(box) {
  return new Chart(box, { xLabel: "t (s)", xDigits: 1, axes: [{ scale: "v", label: "m/s", digits: 2 }], series: speedSeries([]) });
}

/**
 * Values of `ys` (on times `ts`) at the times `xs`, linearly (or held from the last sample: a
 * setpoint's step stays a step); null outside.
 * @param {number[]} xs @param {number[]} ts @param {number[]} ys @param {boolean} [hold]
 */
export function resample(xs, ts, ys, hold = false) {
  let k = 0;
  return xs.map((x) => {
    if (!ts.length || x < ts[0] || x > ts[ts.length - 1]) return null;
    while (k + 1 < ts.length && ts[k + 1] < x) k++;
    while (k > 0 && ts[k] > x) k--;
    const t0 = ts[k], t1 = ts[Math.min(k + 1, ts.length - 1)];
    const y0 = ys[k], y1 = ys[Math.min(k + 1, ys.length - 1)];
    if (hold) return x >= t1 ? y1 : y0;
    return t1 > t0 ? y0 + ((y1 - y0) * (x - t0)) / (t1 - t0) : y0;
  });
}

export class RunsPanel {
  /** @param {HTMLElement} root */
  constructor(root) {
    this.root = root;
    /** @type {number|null} */
    this.selected = null;
    /** @type {any} the selected run's answer (run, metrics, previous_id) */
    this.shown = null;
    /** @type {any} the previous run of its kind's answer (the default overlay) */
    this.previous = null;
    /** @type {number[]} the runs overlaid on the one shown, in the order picked */
    this.overlaid = [];
    /** whether the user picked the overlays (else each run shown gets its previous one) */
    this.picked = false;
    /** @type {Map<number, any>} runs fetched (a kept run never changes) */
    this.answers = new Map();
    /** @type {any[]} the kept runs */
    this.list = [];
    this.charts = WHEELS.map((w) => speedChart(find(root, `#run-chart-${w}`)));
    new ResizeObserver(() => requestAnimationFrame(() => this.resize())).observe(find(root, ".run-charts"));
    find(root, "#run-step").addEventListener("click", () => this.startStep());
    root.querySelectorAll("[data-run-motion]").forEach((b) => {
      const button = /** @type {HTMLElement} */ (b);
      button.addEventListener("click", () => this.startMotion(/** @type {MotionCreate["kind"]} */ (button.dataset.runMotion || "forward")));
    });
    find(root, "#run-cancel").addEventListener("click", () => cancelCurrent().catch((err) => toast(`cancel: ${errorText(err)}`, true)));
  }

  resize() {
    for (const c of this.charts) c.resize();
  }

  /** @param {Job} job */
  showJob(job) {
    find(this.root, "#run-job").textContent = describeJob(job);
    find(this.root, "#run-cancel", HTMLButtonElement).disabled = job.state !== "running";
  }

  async startStep() {
    const value = (/** @type {string} */ id) => Number(find(this.root, id, HTMLInputElement).value);
    /** @type {StepCreate} */
    const body = {
      wheels: /** @type {StepCreate["wheels"]} */ (find(this.root, "#run-wheels", HTMLSelectElement).value),
      speed_m_s: value("#run-speed"),
      hold_s: value("#run-hold"),
    };
    await this.start(() => rest.startStep(body));
  }

  /** @param {MotionCreate["kind"]} kind */
  async startMotion(kind) {
    await this.start(() => rest.startMotion({ kind, distance_m: 1.0, angle_rad: Math.PI / 2 }));
  }

  /** Run a job that records a run; show the run when it is done. @param {() => Promise<Object<string, any>>} start */
  async start(start) {
    /** @type {Job|null} */
    let ended = null;
    await followJob(start, (j) => { this.showJob(j); ended = j; }, "run");
    await this.refresh();
    const result = ended ? /** @type {Job} */ (ended).result : null;
    if (result && typeof result.run_id === "number") await this.select(result.run_id);
  }

  /**
   * Fetch the list of kept runs. When no kept run is shown (a page just opened or reloaded, the
   * shown one dropped as the oldest) the newest is shown: the panel is never left blank while
   * the server keeps runs (a tuning's staircase, a reload after it).
   */
  async refresh() {
    try { this.list = await rest.workbenchListRuns(); } catch (err) { toast(`runs: ${errorText(err)}`, true); return; }
    const ul = find(this.root, "#runs-list");
    if (!this.list.length) { ul.replaceChildren(el("li", { class: "dim empty" }, ["no runs yet"])); return; }
    const kept = this.list.some((r) => r.id === this.selected);
    this.overlaid = this.overlaid.filter((id) => this.list.some((r) => r.id === id));
    ul.replaceChildren(...this.list.slice().reverse().map((r) => {
      const overlay = /** @type {HTMLInputElement} */ (el("input", { type: "checkbox", class: "run-overlay", "data-overlay": String(r.id), title: `overlay run #${r.id} on the run shown`, "aria-label": `overlay run #${r.id}` }));
      overlay.checked = this.overlaid.includes(r.id);
      overlay.disabled = r.id === this.selected;
      overlay.addEventListener("change", () => this.pick(r.id, overlay.checked));
      const item = el("li", { "data-run": String(r.id), class: r.id === this.selected ? "selected" : "" }, [
        overlay,
        el("button", { class: "run-pick", type: "button", title: r.note || `${r.duration_s.toFixed(1)} s recorded` }, [`#${r.id} ${r.label}`]),
        el("span", { class: `small ${r.outcome === "done" ? "dim" : "warn"}` }, [r.outcome]),
      ]);
      item.querySelector("button")?.addEventListener("click", () => this.select(r.id));
      return item;
    }));
    if (!kept) await this.select(this.list[this.list.length - 1].id);
  }

  /** A run's answer (run, metrics, previous_id), fetched once. @param {number} id */
  async answer(id) {
    if (!this.answers.has(id)) this.answers.set(id, await rest.workbenchGetRun(id));
    return this.answers.get(id);
  }

  /**
   * Show run `id`, overlaid with the runs picked, or (none picked yet) with the previous run of
   * its kind: the before / after of a gain change. @param {number} id
   */
  async select(id) {
    let overlaid;
    try {
      this.shown = await this.answer(id);
      const prev = this.shown.previous_id;
      this.previous = prev === null ? null : await this.answer(prev);
      overlaid = this.picked ? this.overlaid.filter((o) => o !== id) : prev === null ? [] : [prev];
      for (const o of overlaid) await this.answer(o);
    } catch (err) {
      toast(`run ${id}: ${errorText(err)}`, true);
      return;
    }
    this.selected = id;
    this.overlaid = overlaid;
    this.markList();
    const csv = find(this.root, "#run-csv", HTMLAnchorElement);
    csv.href = `/api/workbench/runs/${id}/csv`;
    csv.classList.remove("hidden");
    this.draw();
    this.showMetrics();
  }

  /** The list's selection and overlay ticks as they are now. */
  markList() {
    this.root.querySelectorAll("#runs-list li[data-run]").forEach((node) => {
      const li = /** @type {HTMLElement} */ (node);
      const id = Number(li.dataset.run);
      li.classList.toggle("selected", id === this.selected);
      const box = li.querySelector("input.run-overlay");
      if (box instanceof HTMLInputElement) { box.checked = this.overlaid.includes(id); box.disabled = id === this.selected; }
    });
  }

  /** Tick or untick run `id` as an overlay of the run shown. @param {number} id @param {boolean} on */
  async pick(id, on) {
    if (on && this.overlaid.length >= MAX_OVERLAYS) {
      toast(`at most ${MAX_OVERLAYS} runs overlaid: untick one first`, true);
      this.markList();
      return;
    }
    this.picked = true;
    if (on) {
      try { await this.answer(id); } catch (err) { toast(`run ${id}: ${errorText(err)}`, true); this.markList(); return; }
      if (!this.overlaid.includes(id)) this.overlaid = [...this.overlaid, id];
    } else {
      this.overlaid = this.overlaid.filter((o) => o !== id);
    }
    this.markList();
    this.draw();
    if (this.shown) this.showMetrics();
  }

  /** The overlaid runs' answers, in the order picked. */
  overlays() {
    return this.overlaid.map((id) => this.answers.get(id)).filter((a) => a);
  }

  draw() {
    if (!this.shown) return;
    const run = this.shown.run;
    const others = this.overlays().map((a) => a.run);
    // on the longest run's times, so that none is cut
    /** @type {number[]} */
    const t = [run, ...others].reduce((a, r) => (r.t_s[r.t_s.length - 1] > a[a.length - 1] ? r.t_s : a), run.t_s);
    const on = (/** @type {any} */ r, /** @type {number[]} */ ys, hold = false) => (r.t_s === t ? ys : resample(t, r.t_s, ys, hold));
    const ids = others.map((r) => r.id);
    WHEELS.forEach((w, i) => {
      const chart = this.charts[i];
      if (chart.spec.series.length !== 2 + ids.length || chart.spec.series.slice(2).some((x, k) => x.label !== `#${ids[k]} measured`)) chart.setSeries(speedSeries(ids));
      chart.setData([t, on(run, run[w].setpoint_m_s, true), on(run, run[w].measured_m_s), ...others.map((r) => on(r, r[w].measured_m_s))]);
    });
    const with_ = ids.length ? ` · overlaid ${ids.map((id) => `#${id}`).join(", ")}` : "";
    find(this.root, "#run-title").textContent = `#${run.id} ${run.label} · ${run.outcome}${run.note ? ` (${run.note})` : ""}${with_}`;
  }

  showMetrics() {
    const box = find(this.root, "#run-metrics");
    const m = this.shown.metrics;
    // beside each wheel's figures, those of the overlaid runs of the same kind
    const others = this.overlays().filter((a) => a.run.kind === this.shown.run.kind);
    const byWheel = (/** @type {any} */ metrics, /** @type {string} */ w) => (metrics ? metrics.wheels.find((/** @type {any} */ x) => x.wheel === w) : null);
    const wheels = m.wheels.map((/** @type {any} */ x) => x.wheel);
    const head = ["", ...wheels.flatMap((/** @type {string} */ w) => [w, ...others.map((a) => `${w} (#${a.run.id})`)])];
    /** @type {Node[]} */
    const parts = [];
    const stepOf = (/** @type {any} */ x, /** @type {string} */ key) => (x ? x[key] : null);
    for (const [key, title] of [["step", "step up"], ["step_down", "step down"]]) {
      if (!m.wheels.some((/** @type {any} */ x) => x[key])) continue;
      const cells = wheels.map((/** @type {string} */ w) => [stepCells(stepOf(byWheel(m, w), key)), ...others.map((a) => stepCells(stepOf(byWheel(a.metrics, w), key)))]).flat();
      const rows = STEP_ROWS.map((label, r) => [label, ...cells.map((c) => c[r])]);
      parts.push(el("h3", {}, [title]), table(head, rows, { "data-metrics": key }));
    }
    if (m.wheels.some((/** @type {any} */ x) => x.tracking)) {
      const rows = [["RMS error (mm/s)", "rms_error"], ["largest error (mm/s)", "max_abs_error"], ["lag (ms)", "lag_s"]].map(([label, k]) => [label, ...m.wheels.map((/** @type {any} */ x) => fixed(x.tracking ? x.tracking[k] : null, 1, 1000))]);
      parts.push(el("h3", {}, ["tracking"]), table(["", ...wheels], rows, { "data-metrics": "tracking" }));
    }
    if (m.drift) {
      const d = m.drift;
      parts.push(el("p", { id: "run-drift", class: d.within_tolerance ? "ok" : "warn" }, [
        `forward ${fixed(d.distance_m, 3)} m (${d.source}): lateral ${fixed(d.lateral_end_m, 1, 100)} cm at the end, ${fixed(d.lateral_max_m, 1, 100)} cm at most, heading ${fixed(d.heading_change_rad, 1, DEG)}° — ${d.within_tolerance ? "within" : "outside"} the seed's ±${fixed(d.tolerance_m, 0, 100)} cm`,
      ]));
    }
    if (m.turn) {
      const t = m.turn;
      parts.push(el("p", { id: "run-turn" }, [`turned ${fixed(t.turned_rad, 1, DEG)}° (${t.source}), error ${fixed(t.error_rad, 2, DEG)}°, moved ${fixed(t.displacement_m, 1, 100)} cm`]));
    }
    if (!parts.length) parts.push(el("p", { class: "dim" }, ["no metrics for this run"]));
    box.replaceChildren(...parts);
  }
}

/** The tuning assistant. */
export class TuningPanel {
  /** @param {HTMLElement} root @param {RunsPanel} runs for the measured step @param {() => void} onApplied */
  constructor(root, runs, onApplied) {
    this.root = root;
    this.runs = runs;
    this.onApplied = onApplied;
    /** @type {any} */
    this.proposal = null;
    this.charts = WHEELS.map((w) => new Chart(find(root, `#tune-chart-${w}`), {
      xLabel: "t (s)",
      xDigits: 1,
      axes: [{ scale: "v", label: "m/s", digits: 2 }],
      series: [
        { label: "setpoint", color: "--goal", scale: "v" },
        { label: "predicted, current gains", color: "--odom", scale: "v", dash: [6, 4] },
        { label: "predicted, proposed gains", color: "--truth", scale: "v" },
        { label: "measured (step run shown)", color: "--slam", scale: "v", width: 1 },
      ],
    }));
    new ResizeObserver(() => requestAnimationFrame(() => { for (const c of this.charts) c.resize(); })).observe(find(root, ".tune-charts"));
    find(root, "#tune-run").addEventListener("click", () => this.run());
    find(root, "#tune-apply").addEventListener("click", () => this.apply());
  }

  async run() {
    /** @type {TuningCreate} */
    const body = {
      rule: /** @type {TuningCreate["rule"]} */ (find(this.root, "#tune-rule", HTMLSelectElement).value),
      feedforward: /** @type {TuningCreate["feedforward"]} */ (find(this.root, "#tune-ff", HTMLSelectElement).value),
      setpoint_m_s: Number(find(this.root, "#tune-speed", HTMLInputElement).value) || 0.3,
    };
    const job = await followJob(() => rest.startTuning(body), (j) => { find(this.root, "#tune-job").textContent = describeJob(j); }, "tuning");
    if (!job) return;
    this.show(job.result.proposal);
    await this.runs.refresh();
  }

  /** @param {any} p a TuningProposal */
  show(p) {
    this.proposal = p;
    find(this.root, "#tune-apply", HTMLButtonElement).disabled = false;
    const rows = [];
    const models = p.models, cur = p.current, prop = p.gains;
    const pc = p.predicted_current, pp = p.predicted_proposed;
    const both = (/** @type {(w: string, i: number) => string} */ f) => WHEELS.map((w, i) => f(w, i));
    rows.push(["gain K (m/s per duty)", ...both((_, i) => fixed(models[i].gain_m_s, 3))]);
    rows.push(["τ (ms)", ...both((_, i) => fixed(models[i].tau_s, 1, 1000))]);
    rows.push(["dead time (ms)", ...both((_, i) => fixed(models[i].dead_time_s, 1, 1000))]);
    rows.push(["deadband (duty)", ...both((_, i) => fixed(models[i].deadband, 3))]);
    rows.push(["fit R²", ...both((_, i) => fixed(models[i].r2, 4))]);
    for (const g of ["kp", "ki", "trim", "integral_limit"]) {
      rows.push([`${g} now → proposed`, ...both((w) => `${fixed(cur[w][g], 3)} → ${fixed(prop[w][g], 3)}`)]);
    }
    rows.push(["overshoot now → proposed (%)", ...both((_, i) => `${fixed(pc[i].metrics?.overshoot_pct, 1)} → ${fixed(pp[i].metrics?.overshoot_pct, 1)}`)]);
    rows.push(["settling now → proposed (ms)", ...both((_, i) => `${fixed(pc[i].metrics?.settling_time_s, 0, 1000)} → ${fixed(pp[i].metrics?.settling_time_s, 0, 1000)}`)]);
    rows.push(["rise now → proposed (ms)", ...both((_, i) => `${fixed(pc[i].metrics?.rise_time_s, 0, 1000)} → ${fixed(pp[i].metrics?.rise_time_s, 0, 1000)}`)]);
    find(this.root, "#tune-table").replaceChildren(table(["", ...WHEELS], rows, { "data-tuning": "1" }));
    this.draw();
  }

  draw() {
    const p = this.proposal;
    if (!p) return;
    // the step run shown in the runs panel (a gain change's "after": compare it with the prediction)
    const measured = this.runs.shown && this.runs.shown.run.kind === "wheel_step" ? this.runs.shown.run : null;
    const height = measured ? Math.max(...measured.left.setpoint_m_s.map(Math.abs), ...measured.right.setpoint_m_s.map(Math.abs)) : null;
    find(this.root, "#tune-measured").textContent = measured
      ? `measured: run #${measured.id} (${fixed(height, 2)} m/s${Math.abs((height || 0) - p.setpoint_m_s) > 1e-3 ? `; the prediction is for ${fixed(p.setpoint_m_s, 2)} m/s` : ""})`
      : "select a step run to see it measured beside the prediction";
    WHEELS.forEach((w, i) => {
      const t = p.predicted_proposed[i].t_s;
      const meas = measured ? resample(t, measured.t_s, measured[w].measured_m_s) : t.map(() => null);
      this.charts[i].setData([t, p.predicted_proposed[i].setpoint_m_s, p.predicted_current[i].measured_m_s, p.predicted_proposed[i].measured_m_s, meas]);
    });
  }

  async apply() {
    const p = this.proposal;
    if (!p) return;
    const g = (/** @type {string} */ w) => `${w}: kp ${fixed(p.gains[w].kp, 3)}, ki ${fixed(p.gains[w].ki, 3)}, trim ${fixed(p.gains[w].trim, 3)}`;
    const ok = await confirmAction({
      title: "Apply the proposed gains?",
      body: `${g("left")}\n\n${g("right")}\n\nThey go to the bot on PID_GAINS_SET and are in force from its next control tick. Run a step afterwards to compare with the previous run.`,
      ok: "Apply",
    });
    if (!ok) return;
    try {
      await rest.applyTuning();
      toast("proposed gains in force");
      this.onApplied();
    } catch (err) {
      toast(`gains refused: ${errorText(err)}`, true);
    }
  }
}

// SLAM on a recording with other parameters (POST /api/slam-runs), and the two results side by
// side (GET /api/slam-runs/compare): each recording's last map with its SLAM trajectory, the
// relation metric of B against A, and each against the truth where the log has TRUE_POSE.
// A run's result is a new recording (STEM.slam-N.lcm) that replays like any other.

import { errorText, toast } from "../api.js";
import { getCompare, getParams, listRecordings, slamRunsGetRun, startRun } from "../rest.js";
import { byId, el } from "../dom.js";

/**
 * @typedef {{trans_mean_m: number, trans_std_m: number, rot_mean_deg: number, rot_std_deg: number, count: number}} Relations
 * @typedef {{rmse_m: number, count: number}} Ate
 * @typedef {{name: string, trajectory: number[][], map: {width: number, height: number, origin_x_m: number, origin_y_m: number, cell_size_m: number}|null}} Side
 * @typedef {{b_against_a: Relations|null, a_truth: {relations: Relations|null, ate: Ate|null}, b_truth: {relations: Relations|null, ate: Ate|null}, has_truth: boolean, sides: Side[]}} Comparison
 */

const POLL_MS = 1000;
const SIDE_PX = 380;

/** @param {Relations|null} r */
function relations(r) {
  if (!r) return "—";
  return `${(r.trans_mean_m * 100).toFixed(2)} ± ${(r.trans_std_m * 100).toFixed(2)} cm, ${r.rot_mean_deg.toFixed(2)} ± ${r.rot_std_deg.toFixed(2)}° (${r.count})`;
}

function build() {
  const params = el("textarea", { id: "slam-params", rows: "4", spellcheck: "false", placeholder: "hole_width_mm=300\nmap_quality=80" });
  return el("dialog", { id: "slam-dialog", class: "slam-dialog" }, [
    el("div", { class: "panel-head" }, [
      el("h2", { id: "slam-title" }, ["SLAM"]),
      el("div", { class: "toolbar" }, [el("button", { id: "slam-close", class: "btn btn-small" }, ["Close"])]),
    ]),
    el("div", { class: "slam-form" }, [
      el("label", { class: "small" }, ["parameters, one NAME=VALUE a line (the rest as the SLAM node has them):"]),
      params,
      el("details", { class: "small" }, [el("summary", {}, ["all parameters"]), el("div", { id: "slam-param-list", class: "slam-param-list" })]),
      el("div", { class: "slam-actions" }, [
        el("button", { id: "slam-run", class: "btn btn-small btn-primary" }, ["Run SLAM"]),
        el("span", { id: "slam-state", class: "small" }),
        el("span", { class: "spacer" }),
        el("label", { class: "small" }, ["compare with ", el("select", { id: "slam-with" })]),
        el("button", { id: "slam-compare", class: "btn btn-small" }, ["Compare"]),
      ]),
    ]),
    el("div", { id: "slam-result", class: "slam-result" }),
  ]);
}

export class SlamRuns {
  constructor() {
    this.dialog = /** @type {HTMLDialogElement} */ (build());
    document.body.appendChild(this.dialog);
    this.recording = "";
    /** @type {Comparison|null} */
    this.comparison = null;
    /** @type {ReturnType<typeof setTimeout>|null} */
    this.timer = null;
    byId("slam-close").addEventListener("click", () => this.dialog.close());
    byId("slam-run").addEventListener("click", () => this.run());
    byId("slam-compare").addEventListener("click", () => this.compare(/** @type {HTMLSelectElement} */ (byId("slam-with")).value));
  }

  /** @param {string} name a recording */
  async open(name) {
    this.recording = name;
    byId("slam-title").textContent = `SLAM on ${name}`;
    byId("slam-state").textContent = "";
    byId("slam-result").replaceChildren();
    if (!this.dialog.open) this.dialog.showModal();
    try {
      const [params, listing] = await Promise.all([getParams(), listRecordings()]);
      byId("slam-param-list").replaceChildren(...params.map((p) => {
        const item = el("code", { title: "add this line" }, [`${p.name}=${p.value}`]);
        item.addEventListener("click", () => {
          const area = /** @type {HTMLTextAreaElement} */ (byId("slam-params"));
          area.value = `${area.value.trim()}\n${p.name}=${p.value}`.trim();
        });
        return item;
      }));
      const others = listing.recordings.map((/** @type {{name: string}} */ r) => r.name).filter((/** @type {string} */ n) => n !== name);
      const stem = name.replace(/\.lcm$/, "").replace(/\.slam-\d+$/, "");
      const related = others.filter((/** @type {string} */ n) => n.startsWith(`${stem}.`) || n === `${stem}.lcm`);
      byId("slam-with").replaceChildren(...[...related.reverse(), ...others.filter((/** @type {string} */ n) => !related.includes(n))]
        .map((n) => el("option", { value: n }, [n])));
    } catch (err) {
      toast(`SLAM: ${errorText(err)}`, true);
    }
  }

  /** The parameters typed, as {name: value}. */
  params() {
    /** @type {Record<string, string>} */
    const out = {};
    for (const line of /** @type {HTMLTextAreaElement} */ (byId("slam-params")).value.split("\n")) {
      const text = line.trim();
      if (!text || text.startsWith("#")) continue;
      const k = text.indexOf("=");
      if (k <= 0) throw new Error(`"${text}" is not NAME=VALUE`);
      out[text.slice(0, k).trim()] = text.slice(k + 1).trim();
    }
    return out;
  }

  async run() {
    let params;
    try { params = this.params(); } catch (err) { toast(errorText(err), true); return; }
    try {
      const run = await startRun({ recording: this.recording, params });
      this.poll(run.id);
    } catch (err) {
      toast(`SLAM run refused: ${errorText(err)}`, true);
    }
  }

  /** @param {number} id */
  async poll(id) {
    const state = byId("slam-state");
    try {
      const run = await slamRunsGetRun(id);
      if (run.state === "running") {
        state.textContent = `running… ${run.seconds.toFixed(0)} s`;
        this.timer = setTimeout(() => this.poll(id), POLL_MS);
        return;
      }
      if (run.state === "failed") { state.textContent = "failed"; toast(`SLAM run failed: ${run.message}`, true); return; }
      state.textContent = `done in ${run.seconds.toFixed(1)} s: ${run.output}`;
      const select = /** @type {HTMLSelectElement} */ (byId("slam-with"));
      if (![...select.options].some((o) => o.value === run.output)) select.prepend(el("option", { value: run.output }, [run.output]));
      select.value = run.output;
      this.compare(run.output);
    } catch (err) {
      state.textContent = errorText(err);
    }
  }

  /** @param {string} other */
  async compare(other) {
    if (!other) return;
    try {
      this.comparison = /** @type {Comparison} */ (await getCompare({ a: this.recording, b: other }));
      this.showComparison(this.comparison);
    } catch (err) {
      toast(`compare: ${errorText(err)}`, true);
    }
  }

  /** @param {Comparison} c */
  showComparison(c) {
    const canvases = c.sides.map((side) => {
      const canvas = /** @type {HTMLCanvasElement} */ (el("canvas", { width: String(SIDE_PX), height: String(SIDE_PX), class: "slam-map", "data-name": side.name }));
      drawSide(canvas, side);
      return el("figure", {}, [canvas, el("figcaption", { class: "small" }, [side.name, side.map ? "" : " (no map)"])]);
    });
    const [a, b] = c.sides;
    const rows = [
      ["", a.name, b.name],
      ["relation metric, B against A", "", relations(c.b_against_a)],
      ["relation metric against truth", relations(c.a_truth.relations), relations(c.b_truth.relations)],
      ["ATE (SE(2)-aligned) RMSE", ate(c.a_truth.ate), ate(c.b_truth.ate)],
    ];
    const table = el("table", { class: "slam-metrics" }, rows.map((r, i) => el("tr", {}, r.map((v) => el(i ? "td" : "th", {}, [v])))));
    const note = c.has_truth ? "" : "this recording has no TRUE_POSE: no figures against truth";
    byId("slam-result").replaceChildren(el("div", { class: "slam-sides" }, canvases), table, el("div", { class: "small dim" }, [note]));
  }
}

/** @param {Ate|null} a */
function ate(a) {
  return a ? `${(a.rmse_m * 100).toFixed(2)} cm (${a.count})` : "—";
}

/**
 * One side: its map (the recording's map.png) and its SLAM trajectory, fitted to the trajectory.
 * @param {HTMLCanvasElement} canvas @param {Side} side
 */
function drawSide(canvas, side) {
  const ctx = /** @type {CanvasRenderingContext2D} */ (canvas.getContext("2d"));
  const pts = side.trajectory;
  const m = side.map;
  let [x0, x1, y0, y1] = [Infinity, -Infinity, Infinity, -Infinity];
  for (const [, x, y] of pts) { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); }
  if (!Number.isFinite(x0) && m) { x0 = m.origin_x_m; y0 = m.origin_y_m; x1 = x0 + m.width * m.cell_size_m; y1 = y0 + m.height * m.cell_size_m; }
  if (!Number.isFinite(x0)) { x0 = -1; x1 = 1; y0 = -1; y1 = 1; }
  const margin = 1.5;
  const span = Math.max(x1 - x0, y1 - y0) + 2 * margin;
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const k = SIDE_PX / span; // px per m
  const toPx = (/** @type {number} */ x, /** @type {number} */ y) => [SIDE_PX / 2 + (x - cx) * k, SIDE_PX / 2 - (y - cy) * k];
  const trace = () => {
    ctx.strokeStyle = "#38bdf8";
    ctx.lineWidth = 2;
    ctx.beginPath();
    pts.forEach(([, x, y], i) => { const [px, py] = toPx(x, y); if (i) ctx.lineTo(px, py); else ctx.moveTo(px, py); });
    ctx.stroke();
  };
  ctx.fillStyle = "#0d1118";
  ctx.fillRect(0, 0, SIDE_PX, SIDE_PX);
  if (!m) { trace(); return; }
  const img = new Image();
  img.onload = () => {
    const [left, top] = toPx(m.origin_x_m, m.origin_y_m + m.height * m.cell_size_m);
    const size = m.cell_size_m * k;
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(img, left, top, m.width * size, m.height * size);
    trace();
    canvas.dataset.drawn = "1";
  };
  img.src = `api/recordings/${encodeURIComponent(side.name)}/map.png`;
}

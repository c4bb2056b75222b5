// The message inspector (as Foxglove's Raw Messages and Plot panels): pick a channel, see its
// latest decoded message as a tree with each field's unit, its rate, size and type, and plot
// any numeric field over the last messages (uPlot). From GET /api/inspect/{channel}, twice a
// second while open; it shows what the dashboard shows: the live bus, or the replay.

import { errorText } from "../api.js";
import { Chart } from "../charts.js";
import { byId } from "../dom.js";
import { getChannel, listChannels } from "../rest.js";

const POLL_MS = 500;
const MAX_ITEMS = 24; // of a long array shown in the tree (the rest: "… N more")

/** A number as the tree shows it (a time stamp in s keeps its milliseconds). @param {number} v */
const num = (v) => {
  const a = Math.abs(v);
  if (Number.isInteger(v)) return String(v);
  if (a >= 1e12 || (v !== 0 && a < 1e-3)) return v.toExponential(3);
  return a >= 1e5 ? v.toFixed(3) : v.toFixed(4);
};

export class Inspector {
  constructor() {
    this.dialog = /** @type {HTMLDialogElement} */ (byId("inspector"));
    this.select = /** @type {HTMLSelectElement} */ (byId("insp-channel"));
    this.tree = byId("insp-tree");
    this.meta = byId("insp-meta");
    this.fieldLabel = byId("insp-field");
    this.chartBox = byId("insp-chart");
    this.channel = "";
    /** @type {string|null} the field plotted */
    this.field = null;
    /** @type {Chart|null} */
    this.chart = null;
    /** @type {ReturnType<typeof setTimeout> | null} */
    this.timer = null;
    /** the tree's shape, and its value elements by path (updated in place while it holds) */
    this.shape = "";
    /** @type {Map<string, HTMLElement>} */
    this.values = new Map();
    this.select.addEventListener("change", () => this.show(this.select.value));
    this.dialog.addEventListener("close", () => this.stop());
    this.tree.addEventListener("click", (ev) => {
      const b = /** @type {HTMLElement} */ (ev.target).closest("[data-path]");
      if (b) this.plot(/** @type {HTMLElement} */ (b).dataset.path || "");
    });
  }

  /** Open on `channel` (or the one shown last). @param {string} [channel] */
  async open(channel) {
    // not modal: STOP and the rest of the page stay in reach while it is open
    if (!this.dialog.open) this.dialog.show();
    await this.refreshChannels();
    this.show(channel || this.channel || this.select.value);
  }

  async refreshChannels() {
    try {
      const channels = /** @type {{channel: string, rate_hz: number}[]} */ (await listChannels());
      const kept = this.channel;
      this.select.replaceChildren(...channels.map((c) => {
        const o = document.createElement("option");
        o.value = c.channel;
        o.textContent = `${c.channel} · ${c.rate_hz.toFixed(1)} Hz`;
        return o;
      }));
      if (kept) this.select.value = kept;
    } catch (err) { this.meta.textContent = `inspector: ${errorText(err)}`; }
  }

  /** @param {string} channel */
  show(channel) {
    if (channel !== this.channel) { this.field = null; this.shape = ""; this.dropChart(); }
    this.channel = channel;
    if (channel) this.select.value = channel;
    this.stop();
    this.poll();
  }

  /** Plot the field at `path`. @param {string} path */
  plot(path) {
    this.field = path;
    this.dropChart();
    this.poll();
  }

  dropChart() {
    if (this.chart) this.chart.plot.destroy();
    this.chart = null;
    this.chartBox.querySelectorAll(".uplot").forEach((e) => e.remove());
    this.fieldLabel.textContent = "click a number in the tree to plot it";
  }

  async poll() {
    this.timer = null;
    if (!this.dialog.open || !this.channel) return;
    try {
      const m = /** @type {any} */ (await getChannel(this.channel, this.field ? { field: this.field } : {}));
      this.meta.textContent = `${m.type} · ${m.rate_hz.toFixed(1)} Hz · ${m.size_bytes} B · ${m.received} received${m.dropped ? ` · ⚠${m.dropped} bad` : ""}`;
      this.showTree(m.message, m.units);
      if (this.field) this.showSeries(m.series, unitAt(m.units, this.field));
    } catch (err) { this.meta.textContent = `${this.channel}: ${errorText(err)}`; }
    if (this.dialog.open && this.timer === null) this.timer = setTimeout(() => this.poll(), POLL_MS);
  }

  /**
   * The tree of the latest message: rebuilt when its shape (keys, array lengths) changed, else
   * only its values change, so a number under the pointer is not replaced between the press and
   * the release of a click (twice a second).
   * @param {any} message @param {any} units
   */
  showTree(message, units) {
    const shape = JSON.stringify(shapeOf(message));
    if (shape !== this.shape) {
      this.shape = shape;
      this.values.clear();
      this.tree.replaceChildren(...this.rows(message, units, "", 0));
      return;
    }
    for (const [path, v] of leaves(message, "")) {
      const el = this.values.get(path);
      if (!el) continue;
      el.textContent = typeof v === "number" ? num(v) : JSON.stringify(v);
      el.classList.toggle("active", path === this.field);
    }
  }

  /** @param {[number, number][]} series @param {string} unit */
  showSeries(series, unit) {
    const field = /** @type {string} */ (this.field);
    this.fieldLabel.textContent = `${this.channel}.${field}${unit ? ` (${unit})` : ""} · ${series.length} samples`;
    if (!this.chart) {
      this.chart = new Chart(this.chartBox, {
        xLabel: "t − now (s)",
        series: [{ label: field, color: "--slam", scale: "v", digits: 4 }],
        axes: [{ scale: "v", label: unit || field, digits: 2 }],
        height: 200,
      });
    }
    const now = Date.now() / 1000;
    this.chart.resize();
    this.chart.setData([series.map(([t]) => t - now), series.map(([, v]) => v)]);
  }

  /**
   * The tree's rows: `key: value unit`; numbers are buttons that plot them.
   * @param {any} value @param {any} units @param {string} path @param {number} depth
   * @returns {HTMLElement[]}
   */
  rows(value, units, path, depth) {
    if (value === null || typeof value !== "object") return [this.leaf(path.split(".").pop() || "", value, typeof units === "string" ? units : "", path, depth)];
    const out = [];
    const entries = Array.isArray(value) ? value.slice(0, MAX_ITEMS).map((v, i) => [String(i), v]) : Object.entries(value);
    for (const [k, v] of entries) {
      const p = path ? `${path}.${k}` : k;
      const u = Array.isArray(value) ? units : units && typeof units === "object" ? units[k] : "";
      if (v !== null && typeof v === "object") {
        const head = document.createElement("div");
        head.className = "insp-row insp-branch";
        head.style.paddingLeft = `${depth * 14}px`;
        head.textContent = `${k} ${Array.isArray(v) ? `[${v.length}]` : "{…}"}`;
        out.push(head, ...this.rows(v, u, p, depth + 1));
      } else {
        out.push(this.leaf(k, v, typeof u === "string" ? u : "", p, depth));
      }
    }
    if (Array.isArray(value) && value.length > MAX_ITEMS) {
      const more = document.createElement("div");
      more.className = "insp-row dim";
      more.style.paddingLeft = `${depth * 14}px`;
      more.textContent = `… ${value.length - MAX_ITEMS} more`;
      out.push(more);
    }
    return out;
  }

  /** @param {string} key @param {any} v @param {string} unit @param {string} path @param {number} depth */
  leaf(key, v, unit, path, depth) {
    const row = document.createElement("div");
    row.className = "insp-row";
    row.style.paddingLeft = `${depth * 14}px`;
    const k = document.createElement("span");
    k.className = "insp-key";
    k.textContent = `${key}: `;
    row.append(k);
    if (typeof v === "number") {
      const b = document.createElement("button");
      b.className = "insp-num" + (path === this.field ? " active" : "");
      b.dataset.path = path;
      b.title = `plot ${path}`;
      b.textContent = num(v);
      this.values.set(path, b);
      row.append(b);
    } else {
      const s = document.createElement("span");
      s.className = "insp-val";
      s.textContent = JSON.stringify(v);
      this.values.set(path, s);
      row.append(s);
    }
    if (unit) {
      const u = document.createElement("span");
      u.className = "insp-unit dim";
      u.textContent = ` ${unit}`;
      row.append(u);
    }
    return row;
  }

  stop() {
    if (this.timer) clearTimeout(this.timer);
    this.timer = null;
  }
}

/**
 * What the tree's rows depend on but its values do not: keys, array lengths, which leaves are
 * numbers. @param {any} value @returns {any}
 */
function shapeOf(value) {
  if (value === null || typeof value !== "object") return typeof value === "number" ? 0 : "";
  if (Array.isArray(value)) return [value.length, ...value.slice(0, MAX_ITEMS).map(shapeOf)];
  return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, shapeOf(v)]));
}

/**
 * The leaves the tree shows, as [path, value] (the paths `rows` gives them).
 * @param {any} value @param {string} path @returns {[string, any][]}
 */
function leaves(value, path) {
  if (value === null || typeof value !== "object") return [[path, value]];
  const entries = Array.isArray(value) ? value.slice(0, MAX_ITEMS).map((v, i) => [String(i), v]) : Object.entries(value);
  return entries.flatMap(([k, v]) => leaves(v, path ? `${path}.${k}` : k));
}

/** The unit at `path` of a units tree ("" when none). @param {any} units @param {string} path */
function unitAt(units, path) {
  let node = units;
  for (const part of path.split(".")) {
    if (node && typeof node === "object") node = node[part];
    else break;
  }
  return typeof node === "string" ? node : "";
}

// Line charts on uPlot in the theme's colours, with a legend that reads without hovering (the
// series' names and strokes, drawn once beside the title). Each chart is rebuilt with its data
// when the theme changes.

import uPlot from "../vendor/uplot/uPlot.esm.js";
import { cssVar, onThemeChange } from "./theme.js";

/**
 * @typedef {Object} SeriesSpec
 * @property {string} label
 * @property {string} color a CSS colour or custom property ("--slam")
 * @property {string} scale
 * @property {number} [width] px
 * @property {number[]} [dash] e.g. [6, 4]
 * @property {number} [digits] decimals in the hover readout
 *
 * @typedef {Object} AxisSpec
 * @property {string} scale
 * @property {string} label with its unit, e.g. "m/s"
 * @property {0|1|2|3} [side] 3 left (default), 1 right, 2 bottom
 * @property {number} [digits] tick decimals
 * @property {boolean} [grid]
 *
 * @typedef {Object} ChartSpec
 * @property {string} xLabel
 * @property {number} [xDigits]
 * @property {SeriesSpec[]} series
 * @property {AxisSpec[]} axes
 * @property {Record<string, any>} [scales] uPlot scales beside x ({x: {time: false}} is given)
 * @property {number} [height] px
 */

/** @param {string} c */
const colour = (c) => (c.startsWith("--") ? cssVar(c) : c);

/**
 * Tick labels with the same decimals on every tick of an axis: at least `digits`, and as many
 * more as it takes to show each tick exactly ("0.25", never "0.3"; the default formatter drops
 * ticks on small ranges). @param {number} digits
 */
export const tickFormatter = (digits) => (/** @type {any} */ _u, /** @type {(number|null)[]} */ values) => {
  const shown = values.filter((v) => v !== null && Number.isFinite(v));
  let d = digits;
  const exact = (/** @type {number} */ v) => Math.abs(Number(v.toFixed(d)) - v) <= 1e-9 * Math.max(1, Math.abs(v));
  while (d < 6 && !shown.every((v) => exact(/** @type {number} */ (v)))) d++;
  return values.map((v) => (v === null ? "" : v.toFixed(d)));
};
const ticks = tickFormatter;

export class Chart {
  /** @param {HTMLElement} el the chart's box (a `.chart-title` with a `[data-legend]` inside is used) @param {ChartSpec} spec */
  constructor(el, spec) {
    this.el = el;
    this.spec = spec;
    this.height = spec.height || 180;
    /** @type {ArrayLike<number|null>[]} */
    this.data = [[], ...spec.series.map(() => [])];
    this.width = 0;
    this.plot = this.build();
    this.legend();
    onThemeChange(() => {
      this.plot.destroy();
      this.plot = this.build();
      this.legend();
    });
  }

  build() {
    const s = this.spec;
    const axisColour = cssVar("--dim"), grid = cssVar("--canvas-grid"), tick = cssVar("--line");
    const opts = {
      width: Math.max(200, this.el.clientWidth - 8),
      height: this.height,
      pxAlign: 0,
      scales: { x: { time: false }, ...(s.scales || {}) },
      axes: [
        { stroke: axisColour, grid: { stroke: grid }, ticks: { stroke: tick }, label: s.xLabel, values: ticks(s.xDigits ?? 1) },
        ...s.axes.map((a) => ({
          scale: a.scale,
          side: a.side ?? 3,
          label: a.label,
          stroke: axisColour,
          grid: { show: a.grid ?? (a.side ?? 3) === 3, stroke: grid },
          ticks: { stroke: tick },
          values: ticks(a.digits ?? 2),
          size: 54,
          space: 24,
        })),
      ],
      series: [
        { label: s.xLabel },
        ...s.series.map((x) => ({
          label: x.label,
          scale: x.scale,
          stroke: colour(x.color),
          width: x.width ?? 1.5,
          dash: x.dash,
          points: { show: false },
          value: (/** @type {any} */ _u, /** @type {number|null} */ v) => (v == null ? "—" : v.toFixed(x.digits ?? 3)),
        })),
      ],
      legend: { show: false },
      cursor: { drag: { x: false, y: false } },
    };
    const plot = new uPlot(opts, this.data, this.el);
    this.width = 0;
    return plot;
  }

  /** The static legend: one swatch and name per series. */
  legend() {
    const box = this.el.querySelector("[data-legend]");
    if (!box) return;
    box.replaceChildren(...this.spec.series.map((x) => {
      const item = document.createElement("span");
      item.className = "key-item";
      const sw = document.createElement("span");
      sw.className = x.dash ? "swatch dashed" : "swatch";
      const c = colour(x.color);
      sw.style.background = c;
      sw.style.color = c;
      item.append(sw, x.label);
      return item;
    }));
  }

  /** Replace the series (uPlot's are fixed per plot: the plot is built again). @param {SeriesSpec[]} series */
  setSeries(series) {
    this.spec = { ...this.spec, series };
    this.data = [this.data[0] || [], ...series.map(() => [])];
    this.plot.destroy();
    this.plot = this.build();
    this.legend();
  }

  /** @param {ArrayLike<number|null>[]} data x first, then one array per series */
  setData(data) {
    this.data = data;
    this.plot.setData(data);
  }

  /** Fit the box's width (call on a resize; only a changed width redraws). */
  resize() {
    const width = Math.max(200, this.el.clientWidth - 8);
    if (width !== this.width && this.el.clientWidth > 0) {
      this.width = width;
      this.plot.setSize({ width, height: this.height });
    }
  }
}

// The dashboard's layout, kept per browser (localStorage): the view shown (Drive, Workbench,
// Calibration), the side column's width (drag the splitter), each panel folded or not (its ▾)
// and the height of the side panels (drag their bottom edge). "Reset layout" forgets it all.
// Named layouts (the ? overlay): save the current one under a name, switch between them, and
// export / import them as a JSON file; an imported file is checked whole and refused with the
// reason when anything in it is not a layout (nothing is taken from a bad file).

const KEY = "botlab.layout.v1";
const NAMED_KEY = "botlab.layouts.v1";
export const FILE_FORMAT = "botlab-layouts";
export const FILE_VERSION = 1;
const MAX_SIDE_PX = 4000;
const MAX_PANEL_PX = 4000;
const MAX_NAME_CHARS = 40;
const VIEWS = ["drive", "workbench", "calibration"];
const MIN_SIDE_PX = 280;
const MIN_PANEL_PX = 60;

/**
 * @typedef {Object} PanelLayout
 * @property {boolean} [collapsed]
 * @property {number} [height] px
 *
 * @typedef {Object} Saved
 * @property {string} [view]
 * @property {number} [sideWidth] px
 * @property {Record<string, PanelLayout>} [panels]
 */

/** @returns {Saved} */
function load() {
  try {
    const saved = JSON.parse(localStorage.getItem(KEY) || "{}");
    return saved && typeof saved === "object" ? saved : {};
  } catch {
    return {};
  }
}

/** @param {unknown} v @returns {v is Record<string, unknown>} */
const isObject = (v) => !!v && typeof v === "object" && !Array.isArray(v);

/**
 * Check one layout; returns the reason it is not one, or "" when it is.
 * @param {unknown} v @param {string[]} panelNames the panels this dashboard has
 */
export function layoutProblem(v, panelNames) {
  if (!isObject(v)) return "is not an object";
  const extra = Object.keys(v).filter((k) => !["view", "sideWidth", "panels"].includes(k));
  if (extra.length) return `has unknown field(s) ${extra.join(", ")}`;
  if (v.view !== undefined && !(typeof v.view === "string" && VIEWS.includes(v.view))) return `has view ${JSON.stringify(v.view)}, not one of ${VIEWS.join(", ")}`;
  if (v.sideWidth !== undefined && !(typeof v.sideWidth === "number" && v.sideWidth >= MIN_SIDE_PX && v.sideWidth <= MAX_SIDE_PX)) return `has sideWidth ${JSON.stringify(v.sideWidth)}, not a width of ${MIN_SIDE_PX} to ${MAX_SIDE_PX} px`;
  if (v.panels === undefined) return "";
  if (!isObject(v.panels)) return "has panels that are not an object";
  for (const [name, p] of Object.entries(v.panels)) {
    if (!panelNames.includes(name)) return `has a panel "${name}" this dashboard does not have`;
    if (!isObject(p)) return `has panel "${name}" that is not an object`;
    const bad = Object.keys(p).filter((k) => !["collapsed", "height"].includes(k));
    if (bad.length) return `has panel "${name}" with unknown field(s) ${bad.join(", ")}`;
    if (p.collapsed !== undefined && typeof p.collapsed !== "boolean") return `has panel "${name}" with collapsed not true or false`;
    if (p.height !== undefined && !(typeof p.height === "number" && p.height >= MIN_PANEL_PX && p.height <= MAX_PANEL_PX)) return `has panel "${name}" with height ${JSON.stringify(p.height)}, not ${MIN_PANEL_PX} to ${MAX_PANEL_PX} px`;
  }
  return "";
}

/**
 * Parse an exported layouts file: `{format, version, layouts: {name: layout}}`.
 * @param {string} text @param {string[]} panelNames
 * @returns {{layouts: Record<string, Saved>} | {error: string}}
 */
export function parseLayoutsFile(text, panelNames) {
  /** @type {unknown} */
  let data;
  try {
    data = JSON.parse(text);
  } catch {
    return { error: "not a layouts file: it is not JSON" };
  }
  if (!isObject(data) || data.format !== FILE_FORMAT) return { error: `not a layouts file: no "format": "${FILE_FORMAT}"` };
  if (data.version !== FILE_VERSION) return { error: `layouts file version ${JSON.stringify(data.version)}; this dashboard reads version ${FILE_VERSION}` };
  if (!isObject(data.layouts) || !Object.keys(data.layouts).length) return { error: "the file holds no layouts" };
  for (const [name, v] of Object.entries(data.layouts)) {
    if (!name.trim() || name.length > MAX_NAME_CHARS) return { error: `a layout name must be 1 to ${MAX_NAME_CHARS} characters: "${name.slice(0, MAX_NAME_CHARS)}…"` };
    const problem = layoutProblem(v, panelNames);
    if (problem) return { error: `layout "${name}" ${problem}` };
  }
  return { layouts: /** @type {Record<string, Saved>} */ (data.layouts) };
}

/** @returns {Record<string, Saved>} */
function loadNamed() {
  try {
    const named = JSON.parse(localStorage.getItem(NAMED_KEY) || "{}");
    return isObject(named) ? /** @type {Record<string, Saved>} */ (named) : {};
  } catch {
    return {};
  }
}

export class Layout {
  /** @param {(view: string) => void} [onView] called after the view changes */
  constructor(onView) {
    this.saved = load();
    this.onView = onView || (() => {});
    this.view = "drive";
    this.bindViews();
    this.bindSplitter();
    document.querySelectorAll(".panel[data-panel]").forEach((el) => this.bindPanel(/** @type {HTMLElement} */ (el)));
    this.apply();
  }

  save() {
    localStorage.setItem(KEY, JSON.stringify(this.saved));
  }

  /** @param {string} name */
  panel(name) {
    this.saved.panels = this.saved.panels || {};
    return (this.saved.panels[name] = this.saved.panels[name] || {});
  }

  apply() {
    const side = this.saved.sideWidth;
    document.documentElement.style.setProperty("--side-w", side ? `${Math.round(side)}px` : "");
    document.querySelectorAll(".panel[data-panel]").forEach((node) => {
      const el = /** @type {HTMLElement} */ (node);
      const p = (this.saved.panels || {})[el.dataset.panel] || {};
      this.setCollapsed(el, !!p.collapsed);
      el.style.height = p.height ? `${p.height}px` : "";
      el.classList.toggle("sized", !!p.height);
    });
    this.showView(this.saved.view && VIEWS.includes(this.saved.view) ? this.saved.view : "drive", false);
  }

  reset() {
    this.saved = {};
    localStorage.removeItem(KEY);
    this.apply();
  }

  // -- named layouts ---------------------------------------------------------------------------

  /** The panels this dashboard has (an imported layout may name no other). */
  panelNames() {
    return [...document.querySelectorAll(".panel[data-panel]")].map((el) => /** @type {HTMLElement} */ (el).dataset.panel || "");
  }

  /** @returns {Record<string, Saved>} */
  named() {
    return loadNamed();
  }

  /** Save the current layout under `name`; returns the reason when refused, or "". @param {string} name */
  saveAs(name) {
    const n = name.trim();
    if (!n || n.length > MAX_NAME_CHARS) return `a layout name must be 1 to ${MAX_NAME_CHARS} characters`;
    const named = loadNamed();
    named[n] = JSON.parse(JSON.stringify(this.saved));
    localStorage.setItem(NAMED_KEY, JSON.stringify(named));
    return "";
  }

  /** Switch to a saved layout; false when there is none by that name. @param {string} name */
  use(name) {
    const v = loadNamed()[name];
    if (!v || layoutProblem(v, this.panelNames())) return false;
    this.saved = JSON.parse(JSON.stringify(v));
    this.save();
    this.apply();
    return true;
  }

  /** @param {string} name */
  forget(name) {
    const named = loadNamed();
    delete named[name];
    localStorage.setItem(NAMED_KEY, JSON.stringify(named));
  }

  /** The named layouts as the text of a layouts file. */
  exportText() {
    return JSON.stringify({ format: FILE_FORMAT, version: FILE_VERSION, layouts: loadNamed() }, null, 2);
  }

  /**
   * Take the layouts of a file (same names are replaced); the whole file or nothing.
   * @param {string} text @returns {{names: string[]} | {error: string}}
   */
  importText(text) {
    const parsed = parseLayoutsFile(text, this.panelNames());
    if ("error" in parsed) return parsed;
    const named = { ...loadNamed(), ...parsed.layouts };
    localStorage.setItem(NAMED_KEY, JSON.stringify(named));
    return { names: Object.keys(parsed.layouts) };
  }

  // -- views ---------------------------------------------------------------------------------

  bindViews() {
    document.querySelectorAll(".view-tab").forEach((b) => {
      const tab = /** @type {HTMLElement} */ (b);
      tab.addEventListener("click", () => this.showView(tab.dataset.view));
    });
  }

  /** @param {string} view @param {boolean} [remember] */
  showView(view, remember = true) {
    if (!VIEWS.includes(view)) return;
    this.view = view;
    document.body.dataset.view = view;
    document.querySelectorAll("main.view").forEach((m) => m.classList.toggle("hidden", /** @type {HTMLElement} */ (m).dataset.view !== view));
    document.querySelectorAll(".view-tab").forEach((t) => {
      const on = /** @type {HTMLElement} */ (t).dataset.view === view;
      t.classList.toggle("active", on);
      t.setAttribute("aria-selected", String(on));
    });
    if (remember) {
      this.saved.view = view;
      this.save();
    }
    this.onView(view);
  }

  // -- the splitter between the map and the side column ---------------------------------------

  bindSplitter() {
    const splitter = document.getElementById("splitter");
    const side = document.getElementById("side");
    if (!splitter || !side) return;
    /** @type {{x: number, w: number} | null} */
    let drag = null;
    splitter.addEventListener("pointerdown", (ev) => {
      drag = { x: ev.clientX, w: side.getBoundingClientRect().width };
      splitter.setPointerCapture(ev.pointerId);
      splitter.classList.add("dragging");
      ev.preventDefault();
    });
    splitter.addEventListener("pointermove", (ev) => {
      if (!drag) return;
      this.setSideWidth(drag.w - (ev.clientX - drag.x), false);
    });
    const end = () => {
      if (!drag) return;
      drag = null;
      splitter.classList.remove("dragging");
      this.save();
    };
    splitter.addEventListener("pointerup", end);
    splitter.addEventListener("pointercancel", end);
    splitter.addEventListener("dblclick", () => {
      delete this.saved.sideWidth;
      this.save();
      this.apply();
    });
    splitter.addEventListener("keydown", (ev) => {
      const step = ev.key === "ArrowLeft" ? 20 : ev.key === "ArrowRight" ? -20 : 0;
      if (!step) return;
      ev.preventDefault();
      ev.stopPropagation();
      this.setSideWidth(side.getBoundingClientRect().width + step, true);
    });
  }

  /** @param {number} px @param {boolean} persist */
  setSideWidth(px, persist) {
    const w = Math.max(MIN_SIDE_PX, Math.min(px, window.innerWidth * 0.6));
    this.saved.sideWidth = w;
    document.documentElement.style.setProperty("--side-w", `${Math.round(w)}px`);
    if (persist) this.save();
  }

  // -- panels: fold, and drag the bottom edge --------------------------------------------------

  /** @param {HTMLElement} el @param {boolean} collapsed */
  setCollapsed(el, collapsed) {
    el.classList.toggle("collapsed", collapsed);
    const b = el.querySelector(".collapse");
    if (b) b.setAttribute("aria-expanded", String(!collapsed));
  }

  /** @param {HTMLElement} el */
  bindPanel(el) {
    const name = el.dataset.panel;
    const fold = el.querySelector(".collapse");
    fold?.addEventListener("click", () => {
      const collapsed = !el.classList.contains("collapsed");
      this.setCollapsed(el, collapsed);
      this.panel(name).collapsed = collapsed;
      this.save();
    });
    const grip = /** @type {HTMLElement|null} */ (el.querySelector(".resizer"));
    if (!grip) return;
    /** @type {{y: number, h: number} | null} */
    let drag = null;
    grip.addEventListener("pointerdown", (ev) => {
      drag = { y: ev.clientY, h: el.getBoundingClientRect().height };
      grip.setPointerCapture(ev.pointerId);
      ev.preventDefault();
    });
    grip.addEventListener("pointermove", (ev) => {
      if (!drag) return;
      const h = Math.max(MIN_PANEL_PX, Math.round(drag.h + ev.clientY - drag.y));
      el.style.height = `${h}px`;
      el.classList.add("sized");
      this.panel(name).height = h;
    });
    const end = () => {
      if (drag) this.save();
      drag = null;
    };
    grip.addEventListener("pointerup", end);
    grip.addEventListener("pointercancel", end);
    grip.addEventListener("dblclick", () => {
      delete this.panel(name).height;
      el.style.height = "";
      el.classList.remove("sized");
      this.save();
    });
  }
}

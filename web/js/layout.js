// The dashboard's layout, kept per browser (localStorage): the view shown (Drive, Workbench,
// Calibration), the side column's width (drag the splitter), each panel folded or not (its ▾)
// and the height of the side panels (drag their bottom edge). "Reset layout" forgets it all.

const KEY = "botlab.layout.v1";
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

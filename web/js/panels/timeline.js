// Timeline under the map while the server replays a recording: play / pause, speed
// (0.25x to 8x), a scrubber that seeks (PATCH /api/replay), the position, back to live.
// The server reprimes every client after a seek with a new `hello` and that moment's whole
// state, so on `hello` everything shown is dropped (store, grids, scan, PID plots). While a
// recording is open the robot's controls are locked (control.js). Markers over the scrubber show
// the recording's events (GET /api/replay/events: alerts, mission starts and ends, loop
// closures); a marker's tooltip says what happened, a click seeks there.

import { errorText, toast } from "../api.js";
import { changeReplay, closeReplay, getReplayEvents } from "../rest.js";
import { setLocked } from "../control.js";
import { byId, el } from "../dom.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").ReplayFrame} ReplayFrame */
/** @typedef {import("../state.js").Store} Store */
/** @typedef {import("../mapgrid.js").MapFrames} MapFrames */
/** @typedef {import("../mapview.js").MapView} MapView */
/** @typedef {import("../polar.js").PolarPlot} PolarPlot */
/** @typedef {import("./pid.js").PidPanel} PidPanel */
/** @typedef {{store: Store, frames: MapFrames, view: MapView, polar: PolarPlot, pid: PidPanel}} Shown */

export const SPEEDS = [0.25, 0.5, 1, 2, 4, 8];

/** @param {number} s */
export function clock(s) {
  if (!Number.isFinite(s)) return "—";
  const m = Math.floor(s / 60);
  return `${m}:${(s - 60 * m).toFixed(2).padStart(5, "0")}`;
}

function build() {
  const speed = el("select", { id: "tl-speed", title: "replay speed" },
    SPEEDS.map((v) => el("option", { value: String(v) }, [`${v}×`])));
  return el("div", { id: "timeline", class: "timeline hidden" }, [
    el("button", { id: "tl-play", class: "btn btn-small", title: "play / pause" }, ["▶"]),
    speed,
    el("div", { class: "tl-track" }, [
      el("input", { id: "tl-scrub", type: "range", min: "0", max: "1", step: "0.01", value: "0", "aria-label": "replay position" }),
      el("div", { id: "tl-marks", class: "tl-marks" }),
    ]),
    el("span", { id: "tl-time", class: "num small" }, ["0:00.00 / 0:00.00"]),
    el("span", { id: "tl-name", class: "small dim" }),
    el("button", { id: "tl-close", class: "btn btn-small", title: "close the replay: the live robot again" }, ["Back to live"]),
    el("div", { id: "tl-message", class: "tl-message small" }),
  ]);
}

export class TimelinePanel {
  /** @param {Shown} shown what a new view resets */
  constructor(shown) {
    this.shown = shown;
    this.root = build();
    byId("map").closest(".panel-map").querySelector(".map-wrap").after(this.root);
    this.scrub = /** @type {HTMLInputElement} */ (byId("tl-scrub"));
    this.speed = /** @type {HTMLSelectElement} */ (byId("tl-speed"));
    /** @type {ReplayFrame|null} */
    this.replay = null;
    this.dragging = false;
    this.seeking = false;
    /** @type {number|null} a seek asked for while one was on its way */
    this.pendingSeek = null;
    this.seeks = 0; // seeks done (for the tests)
    this.replayFlag = false; // the `status` frame's
    /** @type {string|null} the recording whose markers are shown */
    this.marksFor = null;
    /** @type {{t_s: number, kind: string, label: string}[]} */
    this.events = [];
    this.bind();
  }

  bind() {
    byId("tl-play").addEventListener("click", () => this.change({ playing: !(this.replay && this.replay.playing) }));
    this.speed.addEventListener("change", () => this.change({ speed: Number(this.speed.value) }));
    byId("tl-close").addEventListener("click", () => closeReplay().catch((err) => toast(`replay: ${errorText(err)}`, true)));
    const s = this.scrub;
    s.addEventListener("pointerdown", () => { this.dragging = true; });
    s.addEventListener("input", () => { this.showTime(Number(s.value)); this.seek(Number(s.value)); });
    s.addEventListener("change", () => { this.dragging = false; this.seek(Number(s.value)); });
  }

  /** @param {Record<string, unknown>} body */
  async change(body) {
    try { this.show(/** @type {ReplayFrame} */ (await changeReplay(body))); }
    catch (err) { toast(`replay: ${errorText(err)}`, true); }
  }

  /** Seek to `t_s`; while a seek is on its way only the latest one asked for follows. @param {number} t_s */
  async seek(t_s) {
    if (this.seeking) { this.pendingSeek = t_s; return; }
    this.seeking = true;
    try {
      await changeReplay({ t_s });
      this.seeks += 1;
    } catch (err) {
      toast(`seek: ${errorText(err)}`, true);
    } finally {
      this.seeking = false;
    }
    if (this.pendingSeek !== null) {
      const next = this.pendingSeek;
      this.pendingSeek = null;
      if (next !== t_s) this.seek(next);
    }
  }

  /** @param {number} t_s */
  showTime(t_s) {
    const d = this.replay ? this.replay.duration_s : 0;
    byId("tl-time").textContent = `${clock(t_s)} / ${clock(d)}`;
  }

  /** @param {ReplayFrame} r the `replay` frame (or the REST answer: the same fields) */
  show(r) {
    this.replay = r;
    this.root.classList.toggle("hidden", !r.open);
    this.lock();
    if (!r.open) { this.marksFor = null; return; }
    if (this.marksFor !== r.name) this.loadMarks(r.name || "", r.duration_s);
    byId("tl-play").textContent = r.playing ? "⏸" : "▶";
    byId("tl-name").textContent = r.name || "";
    this.scrub.max = String(r.duration_s);
    if (!this.dragging && !this.seeking && this.pendingSeek === null) {
      this.scrub.value = String(r.t_s);
      this.showTime(r.t_s);
    }
    if (Number(this.speed.value) !== r.speed) this.speed.value = String(r.speed);
    const first = r.first_map_s;
    const early = first !== null && first !== undefined && r.t_s < first;
    const message = r.message || (early ? `the map shown is the first, from ${clock(first)}` : "");
    byId("tl-message").textContent = message;
    const empty = byId("map-empty");
    if (!r.map_at_t) {
      empty.textContent = "this recording holds no map";
      empty.classList.remove("hidden");
    }
  }

  /** Fetch and draw the markers of the recording open. @param {string} name @param {number} duration_s */
  async loadMarks(name, duration_s) {
    this.marksFor = name;
    const marks = byId("tl-marks");
    marks.replaceChildren();
    /** @type {Object<string, any>} */
    let body;
    try { body = await getReplayEvents(); }
    catch (err) { toast(`replay events: ${errorText(err)}`, true); return; }
    if (this.marksFor !== name) return; // another recording opened meanwhile
    this.events = body.events || [];
    const d = duration_s > 0 ? duration_s : 1;
    marks.replaceChildren(...this.events.map((e) => {
      const b = el("button", {
        class: `tl-mark tl-${e.kind}`, type: "button", "data-kind": e.kind, "data-t": String(e.t_s),
        title: `${clock(e.t_s)} ${e.label}`, "aria-label": `${e.label} at ${clock(e.t_s)}`,
      });
      b.style.left = `${(100 * Math.min(Math.max(e.t_s / d, 0), 1)).toFixed(3)}%`;
      b.addEventListener("click", () => { this.scrub.value = String(e.t_s); this.showTime(e.t_s); this.seek(e.t_s); });
      return b;
    }));
  }

  lock() {
    const open = this.replay !== null && this.replay.open;
    const name = open ? this.replay.name : "a recording";
    setLocked(open || this.replayFlag, `replaying ${name}: control is off (STOP still works); Back to live to drive`);
  }

  /** A new view: drop everything shown (its whole state follows). */
  resetView() {
    const { store, frames, view, polar, pid } = this.shown;
    store.resetView();
    frames.reset(() => view.invalidate());
    view.invalidate();
    polar.scan = null;
    polar.draw();
    pid.clear();
    pid.redraw();
    const empty = byId("map-empty");
    empty.textContent = "waiting for a SLAM map…";
    empty.classList.remove("hidden");
  }

  /** @returns {FrameHandlers} */
  handlers() {
    return {
      hello: () => this.resetView(),
      replay: (m) => this.show(m),
      status: (m) => { this.replayFlag = m.replay; this.lock(); },
    };
  }
}

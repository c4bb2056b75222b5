// Map panel: the MapView (grid, C-space, poses, traces, scan, path, goal, waypoints) and its
// toolbar: goal / waypoints / set-pose modes, explore, cancel, fit, follow, layers, export.
// A goal in unknown space, or one that would end a running mission, is asked about first; a new
// pose estimate pauses guidance (Resume, or a new goal, goes on).

import { errorText, toast } from "../api.js";
import { confirmAction } from "../dialog.js";
import { controlAllowed } from "../control.js";
import { byId, buttonById, canvasById, inputById } from "../dom.js";
import { MapFrames } from "../mapgrid.js";
import { MapView } from "../mapview.js";
import { cancelMission, clearTrajectories, createMission, getPoseFit } from "../rest.js";
import { running } from "./status.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../command.js").Command} Command */
/** @typedef {import("../state.js").Store} Store */
/** @typedef {"goal"|"waypoints"|"pose"} Mode */

const HINTS = {
  goal: "<b>click</b> goal · <b>drag</b> goal + heading · <b>right/middle-drag</b> or <b>shift-drag</b> pan · <b>wheel</b> zoom · <b>F</b> fit · <b>?</b> keys",
  waypoints: "<b>click</b> add a waypoint · <b>drag</b> with heading · <b>Run</b> sends the mission · <b>right/middle-drag</b> or <b>shift-drag</b> pan · <b>Esc</b> done",
  pose: "<b>drag</b> from the robot's position toward its heading to set the pose estimate (guidance pauses) · <b>right/middle-drag</b> or <b>shift-drag</b> pan · <b>Esc</b> cancel",
};
const TOUCH_HINTS = {
  goal: "<b>tap</b> goal · <b>drag</b> goal + heading · <b>two fingers</b> pan and zoom",
  waypoints: "<b>tap</b> add a waypoint · <b>drag</b> with heading · <b>Run</b> sends them · <b>two fingers</b> pan and zoom",
  pose: "<b>drag</b> from the robot toward its heading: the pose estimate (guidance pauses) · <b>two fingers</b> pan and zoom",
};
const touchFirst = window.matchMedia("(pointer: coarse)").matches;
/** localStorage: whether Explore comes home at the end ("0": it stops where it ends) */
const EXPLORE_HOME_KEY = "botlab.exploreHome";
const deg = (/** @type {number} */ rad) => ((rad * 180) / Math.PI).toFixed(0);
// Cells whose log-odds lies in [0, UNKNOWN_MAX] are not known free (the planner's thresholds:
// free below 0, a wall above 8).
const UNKNOWN_MAX = 8;

/**
 * What to ask before sending a goal at (x, y), or null: a goal in unknown space, one that ends
 * a running mission.
 * @param {number|null} cell the map's log-odds there (null: off the map)
 * @param {number|null} distance_m from the robot, m
 * @param {import("../protocol.js").Mission|null} mission the mission on the status board
 * @returns {import("../dialog.js").Question|null}
 */
export function goalQuestion(cell, distance_m, mission) {
  const reasons = [];
  const away = distance_m === null ? "" : ` ${distance_m.toFixed(1)} m from the robot`;
  if (cell !== null && cell >= 0 && cell <= UNKNOWN_MAX) {
    reasons.push(`The goal is in unknown space${away}: nothing is mapped there yet, so the planner may find no path, or one through walls it has not seen.`);
  }
  if (running(mission) && mission.kind !== "goal") {
    const what = mission.kind === "explore" ? "the running exploration" : `the running ${mission.kind} mission (${mission.id})`;
    reasons.push(`This goal cancels ${what}.`);
  }
  if (!reasons.length) return null;
  return { title: "Send this goal?", body: reasons.join("\n\n"), ok: "Send the goal" };
}

export class MapPanel {
  /**
   * @param {Store} store
   * @param {Command} command sends a command (over the websocket, else REST)
   */
  constructor(store, command) {
    this.store = store;
    this.command = command;
    this.frames = new MapFrames();
    this.view = new MapView(canvasById("map"), store, this.frames, {
      setGoal: (x, y, theta) => this.setGoal(x, y, theta),
      setPose: (x, y, theta) => this.setPose(x, y, theta),
      addWaypoint: (x, y, theta) => this.addWaypoint(x, y, theta),
      onCursor: (p) => {
        const v = p ? this.frames.map.valueAt(p[0], p[1]) : null;
        byId("map-cursor").textContent = p ? `${p[0].toFixed(2)}, ${p[1].toFixed(2)} m${v === null ? "" : ` · ${v}`}` : "";
      },
      onFollowChange: (on) => byId("btn-follow").classList.toggle("active", on),
    });
    this.frames.onUpdate = (layer) => {
      byId("map-empty").classList.add("hidden");
      if (layer === "map") this.view.onMapUpdate(); else this.view.invalidate();
    };
    this.bindToolbar();
    this.selectMode("goal");
  }

  /** @param {number} x @param {number} y @param {number|null} theta */
  async setGoal(x, y, theta) {
    if (!controlAllowed(toast)) return;
    const [, pose] = this.store.bestPose();
    const distance = pose ? Math.hypot(x - pose.x, y - pose.y) : null;
    const question = goalQuestion(this.frames.map.valueAt(x, y), distance, this.store.status && this.store.status.mission);
    if (question && !(await confirmAction(question))) return;
    // the server's `goal` frame draws it; a refusal comes back as an error (a toast)
    this.command({ type: "goal", x, y, theta }, (reason) => toast(`goal refused: ${reason}`, true));
    toast(`goal ${x.toFixed(2)}, ${y.toFixed(2)}${theta !== null ? `, ${deg(theta)}°` : ""}`);
  }

  /** @param {number} x @param {number} y @param {number} theta */
  async setPose(x, y, theta) {
    if (!controlAllowed(toast)) return;
    this.selectMode("goal");
    // the scan is checked against the map at the new pose first: a pose that fits it much worse
    // than the current one (a heading far off) smears the map for good once SLAM takes it
    let fit = null;
    try { fit = await getPoseFit({ x, y, theta }); } catch (err) { toast(`pose check: ${errorText(err)}`, true); }
    const question = poseQuestion(fit, deg(theta));
    if (question && !(await confirmAction(question))) { toast("pose estimate not set"); return; }
    this.command({ type: "set_pose", x, y, theta });
    // traces drawn with the old estimate go (the server starts them over too), and so do the
    // path and the goal: guidance pauses until Resume or a new goal; truth stays where it is
    this.store.clearTraces(true);
    this.store.path = [];
    this.store.goal = null;
    this.view.invalidate();
    toast(`pose estimate ${x.toFixed(2)}, ${y.toFixed(2)}, ${deg(theta)}°: guidance paused`);
  }

  resume() {
    this.command({ type: "resume" });
  }

  /** @param {number} x @param {number} y @param {number|null} theta */
  addWaypoint(x, y, theta) {
    if (!controlAllowed(toast)) return;
    this.store.draft.push({ x, y, theta });
    this.showDraft();
  }

  showDraft() {
    const n = this.store.draft.length;
    byId("wp-count").textContent = `${n} waypoint${n === 1 ? "" : "s"}`;
    buttonById("wp-run").disabled = n === 0;
    this.view.invalidate();
  }

  async runWaypoints() {
    if (!this.store.draft.length) return;
    const waypoints = this.store.draft.map((w) => (w.theta === null ? { x: w.x, y: w.y } : w));
    try {
      const m = await createMission({ kind: "waypoints", waypoints, return_home: inputById("wp-home").checked });
      toast(`mission ${m.id}: ${waypoints.length} waypoints`);
      this.store.draft = [];
      this.showDraft();
      this.selectMode("goal");
    } catch (err) {
      toast(`mission refused: ${errorText(err)}`, true);
    }
  }

  /** @param {Mode} mode */
  selectMode(mode) {
    this.view.mode = mode;
    for (const m of ["goal", "waypoints", "pose"]) byId(`mode-${m}`).classList.toggle("active", mode === m);
    byId("wp-bar").classList.toggle("hidden", mode !== "waypoints" && this.store.draft.length === 0);
    byId("map-hint").innerHTML = (touchFirst ? TOUCH_HINTS : HINTS)[mode];
  }

  fit() {
    this.view.autoFit = true;
    this.view.fit();
  }

  /** A new map: its frame is new, so every trace, the path and the goal go; the view fits it
   * (and follows it as it grows). */
  startOver() {
    this.store.clearTraces();
    this.store.path = [];
    this.store.goal = null;
    this.fit();
    this.view.invalidate();
  }

  bindToolbar() {
    const view = this.view;
    byId("mode-goal").addEventListener("click", () => this.selectMode("goal"));
    byId("mode-pose").addEventListener("click", () => this.selectMode("pose"));
    byId("mode-waypoints").addEventListener("click", () => { this.selectMode("waypoints"); this.showDraft(); });
    byId("wp-run").addEventListener("click", () => this.runWaypoints());
    byId("wp-undo").addEventListener("click", () => { this.store.draft.pop(); this.showDraft(); });
    byId("wp-clear").addEventListener("click", () => { this.store.draft = []; this.showDraft(); this.selectMode(view.mode); });
    byId("btn-explore").addEventListener("click", async () => {
      const m = this.store.status && this.store.status.mission;
      if (running(m) && !(await confirmAction({ title: "Explore after the running mission?", body: `Mission ${m.id} (${m.kind}) is running: the exploration waits until it ends. Cancel it first to explore now.`, ok: "Queue the exploration" }))) return;
      const home = inputById("explore-home").checked;
      try {
        const created = await createMission({ kind: "explore", return_home: home });
        toast(`exploring (mission ${created.id})${home ? ", then back to the start" : ", stopping where it ends"}`);
      }
      catch (err) { toast(`explore refused: ${errorText(err)}`, true); }
    });
    const home = inputById("explore-home");
    home.checked = localStorage.getItem(EXPLORE_HOME_KEY) !== "0";
    home.addEventListener("change", () => localStorage.setItem(EXPLORE_HOME_KEY, home.checked ? "1" : "0"));
    byId("btn-cancel-mission").addEventListener("click", async () => {
      const m = this.store.status && this.store.status.mission;
      if (!m) return;
      try { await cancelMission(m.id); toast(`mission ${m.id} cancelled`); }
      catch (err) { toast(`cancel: ${errorText(err)}`, true); }
    });
    byId("btn-fit").addEventListener("click", () => this.fit());
    byId("btn-clear-traces").addEventListener("click", async () => {
      try { await clearTrajectories(); this.store.clearTraces(); this.view.invalidate(); toast("traces cleared"); }
      catch (err) { toast(`clear traces: ${errorText(err)}`, true); }
    });
    byId("btn-resume").addEventListener("click", () => this.resume());
    byId("btn-follow").addEventListener("click", () => {
      view.follow = !view.follow;
      byId("btn-follow").classList.toggle("active", view.follow);
      view.invalidate();
    });
    byId("btn-cancel-goal").addEventListener("click", () => {
      this.command({ type: "cancel_goal" }, (reason) => toast(`clear goal: ${reason}`, true));
      this.store.goal = null;
      view.invalidate();
    });
    document.querySelectorAll("#layers input").forEach((el) => {
      const cb = /** @type {HTMLInputElement} */ (el);
      view.layers[cb.dataset.layer] = cb.checked;
      cb.addEventListener("change", () => { view.layers[cb.dataset.layer] = cb.checked; view.invalidate(); });
    });
    window.addEventListener("keydown", (ev) => {
      const t = /** @type {HTMLInputElement} */ (ev.target);
      if (t && t.tagName === "INPUT" && t.type !== "range" && t.type !== "checkbox") return;
      if (ev.ctrlKey || ev.metaKey || ev.altKey || document.querySelector("dialog[open]")) return;
      if (ev.code === "KeyF") this.fit();
      if (ev.code === "Escape") { view.gesture = null; this.selectMode("goal"); view.invalidate(); }
    });
  }

  /** @returns {FrameHandlers} */
  handlers() {
    const store = this.store, view = this.view;
    return {
      pose: (m) => { store.setPose(m.source, m.pose); view.invalidate(); },
      trajectory: (m) => { store.setTrajectory(m.source, m.points); view.invalidate(); },
      scan: (m) => { store.scan = m; store.scanCount += 1; view.invalidate(); },
      path: (m) => { store.path = m.path.poses; view.invalidate(); },
      goal: (m) => { store.goal = m.goal; view.invalidate(); },
      motion: (m) => { store.motion = m.motion; },
      nodes: (m) => { store.nodes = m.nodes; store.nodesAt = performance.now(); },
      status: (m) => {
        store.status = m;
        const active = m.mission && (m.mission.state === "active" || m.mission.state === "pending");
        byId("btn-cancel-mission").classList.toggle("hidden", !active);
        view.invalidate();
      },
    };
  }
}

/**
 * The question to ask before a pose estimate the scan fits much worse than the current one
 * (null: take it). @param {import("../rest.js").PoseFitPublic|null} fit @param {string} heading
 */
export function poseQuestion(fit, heading) {
  if (!fit || !fit.much_worse || fit.new_fit === null || fit.current_fit === null) return null;
  const pct = (/** @type {number} */ f) => `${Math.round(f * 100)} %`;
  return {
    title: "The scan does not fit this pose",
    body: `At this pose (heading ${heading}°) ${pct(fit.new_fit)} of the scan's returns fall on the map's walls, against ${pct(fit.current_fit)} at the current estimate: the heading or the place is most likely wrong. SLAM would build on it and smear the map for good.`,
    ok: "Set it anyway",
  };
}

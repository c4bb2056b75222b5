// Missions a stopped server left unfinished (`interrupted`: a crash, a kill, a power cut), above
// the map: each with Resume (POST /api/missions/{id}/resume: a new mission takes it up, from the
// waypoint it was driving to) and Cancel (DELETE /api/missions/{id}: it becomes `cancelled`, not
// offered again). Both ask first. Fetched when the page connects (each `hello`: a server that
// restarted), after an action here, and every few seconds while any is shown (another browser
// may have taken one up).

import { errorText, toast } from "../api.js";
import { control } from "../control.js";
import { confirmAction } from "../dialog.js";
import { byId, el } from "../dom.js";
import { cancelMission, listMissions, resumeInterrupted } from "../rest.js";

/** @typedef {import("../rest.js").MissionPublic} MissionPublic */
/** @typedef {import("../ws.js").FrameHandlers} FrameHandlers */

const RECHECK_MS = 5000;

/** What is left of an interrupted mission, in words. @param {MissionPublic} m */
export function whatIsLeft(m) {
  if (m.kind === "explore") return `exploration${m.return_home ? " (and home)" : ""}`;
  const left = m.waypoints.filter((w) => !w.reached);
  if (m.kind === "goal") {
    const g = m.waypoints[0];
    return g ? `goal (${g.x.toFixed(2)}, ${g.y.toFixed(2)})` : "goal";
  }
  return `waypoints, ${m.waypoints.length - left.length} of ${m.waypoints.length} reached`;
}

/** What resuming does, for the dialog. @param {MissionPublic} m */
function resumeText(m) {
  const left = m.waypoints.filter((w) => !w.reached);
  if (m.kind === "explore") {
    return `An exploration starts again on the map SLAM has now${m.return_home ? ", and comes home at the end" : ""}.`;
  }
  if (m.kind === "goal") return "The robot drives to the goal again, from where it is now.";
  const first = left[0];
  const from = first ? ` (the first at ${first.x.toFixed(2)}, ${first.y.toFixed(2)})` : "";
  return `A new mission drives to the ${left.length} waypoint${left.length === 1 ? "" : "s"} it had not reached${from}, from where the robot is now.`;
}

export class InterruptedMissions {
  constructor() {
    this.box = byId("interrupted");
    /** @type {MissionPublic[]} the interrupted missions not taken up, oldest first */
    this.missions = [];
    /** @type {number|null} */
    this.timer = null;
    /** @type {string|null} the mission being resumed or cancelled from here */
    this.busy = null;
    /** what is drawn, to draw again only when it changed (a re-check does not replace the buttons) */
    this.drawn = "";
  }

  /** Fetch the missions and show the interrupted ones not taken up yet. */
  async refresh() {
    let all;
    try { all = await listMissions(); } catch (err) { toast(`missions: ${errorText(err)}`, true); return; }
    this.missions = all.filter((m) => m.state === "interrupted" && !m.resumed_as);
    this.render();
    if (this.timer !== null) clearTimeout(this.timer);
    this.timer = this.missions.length ? window.setTimeout(() => { this.timer = null; this.refresh(); }, RECHECK_MS) : null;
  }

  render() {
    const key = JSON.stringify([this.busy, control.locked, this.missions.map((m) => m.id)]);
    if (key === this.drawn) return;
    this.drawn = key;
    this.box.classList.toggle("hidden", this.missions.length === 0);
    this.box.replaceChildren(...this.missions.map((m) => {
      const resume = el("button", { class: "btn btn-small btn-primary", "data-resume": m.id, title: "take it up as a new mission" }, ["Resume…"]);
      const cancel = el("button", { class: "btn btn-small", "data-cancel": m.id, title: "mark it cancelled: it is not offered again" }, ["Cancel…"]);
      const locked = /** @type {HTMLButtonElement} */ (resume);
      locked.disabled = control.locked || this.busy === m.id;
      if (control.locked) locked.title = control.reason;
      /** @type {HTMLButtonElement} */ (cancel).disabled = this.busy === m.id;
      resume.addEventListener("click", () => this.resume(m));
      cancel.addEventListener("click", () => this.cancel(m));
      return el("div", { class: "interrupted-row", "data-mission": m.id, title: m.message }, [
        el("span", { class: "interrupted-text" }, [`Mission ${m.id} (${whatIsLeft(m)}) was interrupted: the server stopped while it ran.`]),
        resume,
        cancel,
      ]);
    }));
  }

  /** @param {MissionPublic} m */
  async resume(m) {
    const ok = await confirmAction({ title: `Resume mission ${m.id}?`, body: `${resumeText(m)} It waits behind a running mission, if any.`, ok: "Resume" });
    if (!ok) return;
    await this.act(m.id, async () => {
      const taken = await resumeInterrupted(m.id);
      toast(`mission ${m.id} resumed as ${taken.id}`);
    }, `resume ${m.id}`);
  }

  /** @param {MissionPublic} m */
  async cancel(m) {
    const ok = await confirmAction({ title: `Cancel mission ${m.id}?`, body: "It is marked cancelled and not offered again (it stays in the mission history).", ok: "Cancel mission" });
    if (!ok) return;
    await this.act(m.id, async () => {
      await cancelMission(m.id);
      toast(`mission ${m.id} cancelled`);
    }, `cancel ${m.id}`);
  }

  /** @param {string} id @param {() => Promise<void>} action @param {string} what */
  async act(id, action, what) {
    this.busy = id;
    this.render();
    try { await action(); } catch (err) { toast(`${what}: ${errorText(err)}`, true); }
    this.busy = null;
    await this.refresh();
  }

  /** @returns {FrameHandlers} */
  handlers() {
    return { hello: () => { this.refresh(); } };
  }
}

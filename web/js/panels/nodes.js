// Nodes panel: each supervised worker with its state, pid, restarts and uptime, buttons to start,
// stop and restart it (POST /api/nodes/{name}/{action}) and to open its log. Stopping or
// restarting SLAM asks first (the map freezes, or comes back from its checkpoint), as does stopping a
// node a running mission needs.

import { errorText, toast } from "../api.js";
import { nodeAction } from "../rest.js";
import { confirmAction } from "../dialog.js";
import { byId } from "../dom.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").NodeInfo} NodeInfo */

/** @param {number|null} s */
function uptime(s) {
  if (!Number.isFinite(s)) return "—";
  if (s < 60) return `${Math.round(s)} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

const ACTIONS = /** @type {const} */ ([["start", "▶"], ["stop", "■"], ["restart", "↻"]]);

/**
 * What stopping or restarting a node costs, or null when it needs no question.
 * @param {string} name @param {"start"|"stop"|"restart"} action @param {boolean} missionActive
 * @returns {import("../dialog.js").Question|null}
 */
export function nodeActionQuestion(name, action, missionActive) {
  if (action === "start") return null;
  if (name === "slam") {
    return action === "stop"
      ? { title: "Stop SLAM?", body: "The map stops growing and the pose is no longer corrected: the robot drives on odometry alone, and a running mission may go astray. The map is kept (checkpointed) and comes back when SLAM starts.", ok: "Stop SLAM", danger: true }
      : { title: "Restart SLAM?", body: "SLAM resumes its checkpoint (the map and pose of at most a few seconds ago) and relocalizes on it: the map is kept. To start a blank map, use “new map”.", ok: "Restart SLAM", danger: true };
  }
  if (missionActive && ["planner", "guidance", "explorer"].includes(name)) {
    return { title: `${action === "stop" ? "Stop" : "Restart"} the ${name}?`, body: `A mission is running and needs the ${name}: it may stall or fail.`, ok: action === "stop" ? "Stop" : "Restart", danger: true };
  }
  return null;
}

export class NodesPanel {
  /**
   * @param {() => boolean} missionActive whether a mission runs now
   * @param {(node: string) => void} openLog show a node's log
   * @param {(names: string[]) => void} [onNodes] the node names, on each change
   */
  constructor(missionActive, openLog, onNodes) {
    this.missionActive = missionActive;
    this.openLog = openLog;
    this.onNodes = onNodes || (() => {});
    this.shownAt = 0; // performance.now() of the last `nodes` frame
  }

  // `nodes` frames come on change only, so running nodes' uptimes are advanced here, in place
  // (rebuilding the rows would swallow clicks on their buttons).
  tickUptimes() {
    const age_s = (performance.now() - this.shownAt) / 1000;
    document.querySelectorAll("#nodes-body td.up[data-running='1']").forEach((td) => {
      const cell = /** @type {HTMLElement} */ (td);
      cell.textContent = uptime(Number(cell.dataset.base) + age_s);
    });
  }

  /** @param {string} name @param {"start"|"stop"|"restart"} action */
  async act(name, action) {
    const question = nodeActionQuestion(name, action, this.missionActive());
    if (question && !(await confirmAction(question))) return;
    try { await nodeAction(name, action); toast(`${action} ${name}`); }
    catch (err) { toast(`${action} ${name}: ${errorText(err)}`, true); }
  }

  /** @param {NodeInfo} n */
  row(n) {
    const tr = document.createElement("tr");
    tr.dataset.node = n.name;
    const name = document.createElement("td");
    name.className = "node-name";
    // a joined process ("planner+guidance+explorer") may break after each "+"
    n.name.split("+").forEach((part, i) => {
      if (i > 0) name.append("+", document.createElement("wbr"));
      name.append(part);
    });
    const state = document.createElement("td");
    const badge = document.createElement("span");
    badge.className = `badge ${n.state}`;
    badge.textContent = n.state + (n.last_exit_code !== null && n.state !== "running" && n.state !== "stopped" ? ` (${n.last_exit_code})` : "");
    state.appendChild(badge);
    const pid = document.createElement("td");
    pid.className = "opt";
    pid.textContent = String(n.pid ?? "—");
    const restarts = document.createElement("td");
    restarts.className = "opt";
    restarts.textContent = String(n.restarts ?? 0);
    const up = document.createElement("td");
    up.className = "up";
    up.textContent = uptime(n.uptime_s);
    up.dataset.base = String(n.uptime_s ?? 0);
    up.dataset.running = n.state === "running" && Number.isFinite(n.uptime_s) ? "1" : "0";
    const acts = document.createElement("td");
    acts.className = "acts";
    for (const [action, label] of ACTIONS) {
      const b = document.createElement("button");
      b.className = "btn btn-small";
      b.textContent = label;
      b.title = `${action} ${n.name}`;
      b.dataset.action = action;
      b.addEventListener("click", () => this.act(n.name, action));
      acts.appendChild(b);
    }
    const log = document.createElement("button");
    log.className = "btn btn-small";
    log.textContent = "log";
    log.title = `${n.name}'s output`;
    log.dataset.action = "log";
    log.addEventListener("click", () => this.openLog(n.name));
    acts.appendChild(log);
    tr.append(name, state, pid, restarts, up, acts);
    return tr;
  }

  /** @param {NodeInfo[]} nodes */
  show(nodes) {
    this.shownAt = performance.now();
    const body = byId("nodes-body");
    this.onNodes(nodes.map((n) => n.name));
    if (nodes.length === 0) {
      body.innerHTML = '<tr><td colspan="6" class="dim">no nodes reported</td></tr>';
      return;
    }
    body.replaceChildren(...nodes.map((n) => this.row(n)));
  }

  /** @returns {FrameHandlers} */
  handlers() {
    return { nodes: (m) => this.show(m.nodes) };
  }
}

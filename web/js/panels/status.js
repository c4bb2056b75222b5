// Top bar and status bar: connection, protocol version, pose readout, mission / SLAM /
// planner / guidance state, replay, channel rates, frames this browser missed.

import { toast } from "../api.js";
import { byId } from "../dom.js";
import { PROTOCOL_VERSION } from "../protocol.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").StatusFrame} StatusFrame */
/** @typedef {import("../protocol.js").RatesFrame} RatesFrame */
/** @typedef {import("../protocol.js").Pose2D} Pose2D */

// Channels shown first in the status bar, in this order; any others follow.
const MAIN_CHANNELS = ["LIDAR", "MBOT_ODOMETRY", "SLAM_POSE", "SLAM_MAP", "TRUE_POSE", "WHEEL_TELEMETRY", "CONTROLLER_PATH"];
// Channels that should always carry traffic when the bot is up (red at 0 Hz); the others are
// sent on change (a path, a status) and are only dimmed.
const PERIODIC = new Set(["LIDAR", "MBOT_ODOMETRY", "WHEEL_TELEMETRY", "MBOT_ENCODERS", "MBOT_IMU"]);
const $ = byId;

/** @param {"connecting"|"connected"|"reconnecting"} state @param {string} [detail] */
export function showConnection(state, detail = "") {
  const el = $("conn");
  el.dataset.state = state;
  el.className = state === "connected" ? "pill pill-ok" : "pill pill-bad";
  el.textContent = state === "connected" ? "connected" : state === "reconnecting" ? `reconnecting${detail}` : "connecting…";
  document.body.classList.toggle("offline", state !== "connected");
}

/** @param {number|null|undefined} v @param {number} [n] */
const fmt = (v, n = 2) => (Number.isFinite(v) ? v.toFixed(n) : "—");

/** @param {string|null} src @param {Pose2D|null} p */
export function showPose(src, p) {
  $("pose-x").textContent = p ? `${fmt(p.x)} m` : "—";
  $("pose-y").textContent = p ? `${fmt(p.y)} m` : "—";
  $("pose-th").textContent = p ? `${fmt((p.theta * 180) / Math.PI, 1)}°` : "—";
  $("pose-src").textContent = src ? `(${src})` : "";
}

/** @param {StatusFrame} status */
function showStatus(status) {
  const m = status.mission;
  let mission = "idle";
  if (m) {
    const pct = typeof m.progress === "number" ? ` ${Math.round(m.progress * 100)} %` : "";
    const wp = m.kind === "waypoints" && m.current !== null && m.current !== undefined && m.waypoints
      ? ` · wp ${m.current + 1}/${m.waypoints.length}` : "";
    mission = `${m.kind ?? "mission"} ${m.state}${pct}${wp}`;
    $("mission").title = m.message || "";
  } else if (status.exploration) {
    mission = `explore ${status.exploration.state ?? ""}`;
  }
  $("mission").textContent = mission;
  const slam = status.slam;
  $("slam-mode").textContent = slam ? slam.mode : "—";
  const plan = status.planner;
  $("plan").textContent = plan ? `${plan.result}${Number.isFinite(plan.path_length_m) && plan.path_length_m > 0 ? ` ${plan.path_length_m.toFixed(2)} m` : ""}` : "—";
  $("plan").title = plan ? `${plan.message || ""} (${plan.num_waypoints} waypoints, ${plan.plan_time_ms} ms, ${plan.replans} replans)` : "";
  const g = status.guidance;
  $("guidance").textContent = g ? `${g.state}${Number.isFinite(g.distance_to_goal_m) ? ` ${g.distance_to_goal_m.toFixed(2)} m` : ""}` : "—";
  $("guidance").title = g ? `${g.message || ""} (cross-track ${g.cross_track_m} m, ${g.recoveries} recoveries)` : "";
}

/** @param {RatesFrame} rates */
function showRates(rates) {
  const box = $("rates");
  const ch = rates.channels || {};
  const live = (/** @type {string} */ n) => ch[n] > 0;
  // the main channels always, the others only while they carry traffic
  const names = [
    ...MAIN_CHANNELS.filter((n) => n in ch),
    ...Object.keys(ch).filter((n) => !MAIN_CHANNELS.includes(n) && live(n)).sort(),
  ];
  const silent = Object.keys(ch).filter((n) => !names.includes(n)).sort();
  const items = names.map((n) => {
    const el = document.createElement("span");
    el.className = live(n) ? "rate" : PERIODIC.has(n) ? "rate stale" : "rate idle";
    el.dataset.channel = n;
    const name = document.createElement("span");
    name.className = "ch";
    name.textContent = n;
    const bad = rates.dropped && rates.dropped[n] ? ` ⚠${rates.dropped[n]} bad` : "";
    el.append(name, ` ${fmt(ch[n], 1)} Hz${bad}`);
    return el;
  });
  if (silent.length) {
    const el = document.createElement("span");
    el.className = "rate dim";
    el.title = silent.join("\n");
    el.textContent = `+${silent.length} silent`;
    items.push(el);
  }
  box.replaceChildren(...items);
  $("ws-dropped").textContent = `ws dropped ${rates.ws_dropped ?? 0}`;
}

/** The replay badge: the server's state comes from a recording, not the live bus. */
function showReplay(/** @type {boolean} */ replay) {
  $("replay").classList.toggle("hidden", !replay);
  document.body.classList.toggle("replay", replay);
}

/** @type {FrameHandlers} */
export const handlers = {
  hello: (m) => {
    document.body.dataset.wsVersion = String(m.version);
    if (m.version !== PROTOCOL_VERSION) toast(`server speaks /ws protocol ${m.version}, this page ${PROTOCOL_VERSION}: reload`, true);
  },
  status: (m) => { showStatus(m); showReplay(m.replay); },
  rates: (m) => showRates(m),
  error: (m) => toast(`server: ${m.message}`, true),
};

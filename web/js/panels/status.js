// Top bar and status bar: connection, protocol version, pose readout, mission (with the
// explorer's real figures, and Resume while guidance is paused), SLAM / planner / guidance state
// in plain words, the battery (volts and a charge estimate, coloured by its level), replay, channel
// rates, frames this browser missed; a toast when a mission ends.

import { toast } from "../api.js";
import { byId } from "../dom.js";
import { PROTOCOL_VERSION } from "../protocol.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").StatusFrame} StatusFrame */
/** @typedef {import("../protocol.js").RatesFrame} RatesFrame */
/** @typedef {import("../protocol.js").Pose2D} Pose2D */
/** @typedef {import("../protocol.js").Mission} Mission */
/** @typedef {import("../protocol.js").PlannerStatus} PlannerStatus */
/** @typedef {import("../protocol.js").BatteryReadout} BatteryReadout */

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

/** @param {Mission|null|undefined} m */
export const running = (m) => !!m && (m.state === "active" || m.state === "pending");

/**
 * The exploration in figures: "exploring · 23.4 m² free · 5 frontiers · next 1.8 m".
 * @param {Mission} m @param {StatusFrame} status
 */
function exploreText(m, status) {
  const p = m.exploration || status.exploration_progress;
  const state = m.exploration_state;
  if (state === "returning_home") return `returning home${p && Number.isFinite(p.goal_distance_m) ? ` · ${p.goal_distance_m.toFixed(1)} m` : ""}`;
  if (!p || state === null || state === "initializing") return "exploring: waiting for a map and a pose";
  const parts = [`exploring · ${p.known_free_m2.toFixed(1)} m² free`, `${p.frontiers} frontier${p.frontiers === 1 ? "" : "s"}`];
  if (Number.isFinite(p.goal_distance_m)) parts.push(`next ${p.goal_distance_m.toFixed(1)} m`);
  return parts.join(" · ");
}

/**
 * What the mission readout says: only a running mission; "idle" once it ended.
 * @param {StatusFrame} status
 * @returns {{text: string, title: string}}
 */
export function missionText(status) {
  const m = status.mission;
  if (!running(m)) {
    return { text: "idle", title: m ? `last: ${m.kind} ${m.id} ${m.state}${m.message ? `: ${m.message}` : ""}` : "" };
  }
  const home = m.kind === "explore" ? (m.return_home ? " · then back to the start" : " · stops where it ends") : "";
  const title = `${m.kind} ${m.id} ${m.state}${home}${m.message ? `: ${m.message}` : ""}`;
  if (status.paused) return { text: `${m.kind === "explore" ? "exploration" : m.kind} paused: ${status.paused}`, title };
  if (m.state === "pending") return { text: `${m.kind} waiting`, title };
  if (m.kind === "explore") return { text: exploreText(m, status), title };
  if (m.kind === "waypoints" && m.current !== null && m.waypoints) {
    const pct = typeof m.progress === "number" ? ` · ${Math.round(m.progress * 100)} %` : "";
    return { text: `waypoints ${m.current + 1}/${m.waypoints.length}${pct}`, title };
  }
  return { text: m.kind, title };
}

/** The planner's last answer in plain words. @param {PlannerStatus|null} plan */
export function planText(plan) {
  if (!plan) return "—";
  const length = Number.isFinite(plan.path_length_m) && plan.path_length_m > 0 ? ` ${plan.path_length_m.toFixed(2)} m` : "";
  switch (plan.result) {
    case "planned": return `planned${length}`;
    case "goal_adjusted": return `goal moved to a free cell ·${length}`;
    case "no_path": return "no path";
    case "goal_outside_map": return "goal off the map";
    case "no_map": return "waiting for a map";
    default: return "idle";
  }
}

// The status board's fields this bar (or another panel) shows in its own way; any other status
// channel (a new row of botlab/channels.py) gets a readout of its own below, with no edit here.
const SHOWN_ELSEWHERE = new Set(["type", "mission", "replay", "paused", "slam", "planner", "guidance", "odometry", "sim", "exploration", "exploration_progress", "battery"]);

const BATTERY_WORDS = { ok: "ok", low: "low: charge it soon", critical: "critical: stop and charge it" };

/**
 * The battery in the status bar: "11.62 V · ~73 %", coloured by its level; hidden until a
 * reading comes (a bus without MBOT_ANALOG_IN).
 * @param {BatteryReadout|null} battery
 */
export function showBattery(battery) {
  const box = $("battery-readout");
  box.classList.toggle("hidden", !battery);
  box.dataset.level = battery ? battery.level : "";
  if (!battery) return;
  const pct = Number.isFinite(battery.percent_estimate) ? Math.round(Number(battery.percent_estimate)) : null;
  $("battery").textContent = `${fmt(battery.volts)} V${pct === null ? "" : ` · ~${pct} %`}`;
  const words = BATTERY_WORDS[battery.level] ?? battery.level;
  box.title = `battery ${fmt(battery.volts)} V, ${words}; charge about ${pct ?? "—"} % (an estimate from the voltage, MBOT_ANALOG_IN)`;
}

/** A status message in a few words: its state, mode or message, else that it came. @param {any} value */
function statusWords(value) {
  if (!value || typeof value !== "object") return String(value ?? "—");
  for (const key of ["state", "mode", "status", "message"]) if (typeof value[key] === "string" && value[key]) return value[key];
  return "reported";
}

/** A readout per status channel the bar has none for. @param {StatusFrame} status */
function showOtherStatuses(status) {
  let after = $("guidance").closest(".readout");
  for (const [name, value] of Object.entries(status)) {
    if (SHOWN_ELSEWHERE.has(name) || value === null) continue;
    let box = /** @type {HTMLElement|null} */ (document.querySelector(`.readout[data-status="${CSS.escape(name)}"]`));
    if (!box) {
      box = document.createElement("div");
      box.className = "readout readout-extra";
      box.dataset.status = name;
      const label = document.createElement("span");
      label.className = "lbl";
      label.textContent = name.replaceAll("_", " ");
      const shown = document.createElement("span");
      shown.className = "num";
      box.append(label, " ", shown);
      after?.after(box);
    }
    const shown = /** @type {HTMLElement} */ (box.querySelector(".num"));
    shown.textContent = statusWords(value);
    box.title = JSON.stringify(value);
    after = box;
  }
}

const GUIDANCE_WORDS = { idle: "idle", following: "following", turning: "turning", reached: "reached", waiting_pose: "waiting for a pose", recovering: "recovering", failed: "failed" };

export class StatusPanel {
  constructor() {
    /** @type {Mission|null} the last running mission seen, to tell when it ends */
    this.lastRunning = null;
    /** @type {(() => void)|null} folds the rates into the status bar's room again */
    this.fitRates = null;
    /** @type {ResizeObserver|null} */
    this.ratesObserver = null;
  }

  /** @param {StatusFrame} status */
  show(status) {
    const m = missionText(status);
    $("mission").textContent = m.text;
    $("mission").title = m.title;
    $("btn-resume").classList.toggle("hidden", !status.paused);
    const paused = $("map-paused");
    paused.classList.toggle("hidden", !status.paused);
    if (status.paused) paused.textContent = `Guidance paused: ${status.paused}. Resume, or send a goal.`;
    this.noticeEnd(status.mission);
    const slam = status.slam;
    $("slam-mode").textContent = slam ? slam.mode : "—";
    const plan = status.planner;
    $("plan").textContent = planText(plan);
    $("plan").title = plan ? `${plan.message || ""} (${plan.num_waypoints} waypoints, ${plan.plan_time_ms} ms, ${plan.replans} replans)` : "";
    const g = status.guidance;
    $("guidance").textContent = g ? `${GUIDANCE_WORDS[g.state] ?? g.state}${g.state !== "idle" && Number.isFinite(g.distance_to_goal_m) ? ` ${g.distance_to_goal_m.toFixed(2)} m` : ""}` : "—";
    $("guidance").title = g ? `${g.message || ""} (cross-track ${g.cross_track_m} m, ${g.recoveries} recoveries)` : "";
    showBattery(status.battery);
    showOtherStatuses(status);
  }

  /** A toast when the mission that ran has ended. @param {Mission|null} m */
  noticeEnd(m) {
    const was = this.lastRunning;
    this.lastRunning = running(m) ? m : null;
    if (!was || (m && m.id === was.id && running(m))) return;
    if (!m || m.id !== was.id) return; // replaced: the new one speaks for itself
    const what = was.kind === "explore" ? "exploration" : was.kind === "goal" ? "goal" : `mission ${m.id}`;
    const words = { succeeded: "done", failed: "failed", cancelled: "cancelled" };
    toast(`${what} ${words[m.state] ?? m.state}${m.message ? `: ${m.message}` : ""}`, m.state === "failed");
  }

  /** @param {RatesFrame} rates */
  showRates(rates) {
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
    const more = document.createElement("span");
    more.className = "rate dim rates-more";
    items.push(more);
    box.replaceChildren(...items);
    // what does not fit whole goes behind "+N" (its tooltip lists it): no channel cut mid-word
    const shown = items.slice(0, -1);
    const fit = () => {
      const folded = [];
      const showMore = () => {
        const n = folded.length + silent.length;
        more.textContent = n ? `+${n}${folded.length ? "" : " silent"}` : "";
        more.title = [...folded.map((e) => e.textContent), ...silent.map((c) => `${c} (silent)`)].join("\n");
        more.classList.toggle("hidden", n === 0);
      };
      for (const el of shown) el.classList.remove("hidden");
      showMore();
      let i = shown.length;
      while (i > 0 && box.clientWidth > 0 && box.scrollWidth > box.clientWidth + 1) {
        const last = shown[--i];
        last.classList.add("hidden");
        folded.unshift(last);
        showMore();
      }
    };
    fit();
    // the box's width is what its neighbours leave (an alert chip, the counters), not its content:
    // fit again whenever they change it, not only when the next rates frame comes
    this.fitRates = fit;
    if (!this.ratesObserver) {
      this.ratesObserver = new ResizeObserver(() => this.fitRates && this.fitRates());
      this.ratesObserver.observe(box);
    }
    $("ws-dropped").textContent = `ws dropped ${rates.ws_dropped ?? 0}`;
  }

  /** @returns {FrameHandlers} */
  handlers() {
    return {
      hello: (m) => {
        document.body.dataset.wsVersion = String(m.version);
        if (m.version !== PROTOCOL_VERSION) toast(`server speaks /ws protocol ${m.version}, this page ${PROTOCOL_VERSION}: reload`, true);
      },
      status: (m) => { this.show(m); showReplay(m.replay); },
      rates: (m) => this.showRates(m),
      error: (m) => toast(`server: ${m.message}`, true),
    };
  }
}

/** The replay badge: the server's state comes from a recording, not the live bus. */
function showReplay(/** @type {boolean} */ replay) {
  $("replay").classList.toggle("hidden", !replay);
  document.body.classList.toggle("replay", replay);
}

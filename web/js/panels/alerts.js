// Alerts panel (Foxglove's Problems, Nav2's diagnostics): what went wrong, newest first, with its
// level, time, repeat count and source; unacknowledged ones in bold with an Ack button; a click
// shows the detail (a crashed node's last log lines, SLAM's figures). The latest unacknowledged
// warning or error stays in the status bar's chip until it is acknowledged (✓ or K).

import { toast } from "../api.js";
import { byId } from "../dom.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").Alert} Alert */
/** @typedef {import("../command.js").Command} Command */

const LEVELS = { info: 0, warning: 1, error: 2 };

/** HH:MM:SS, local time. @param {number|null} s */
const clock = (s) => (s === null ? "" : new Date(s * 1000).toLocaleTimeString([], { hour12: false }));

/**
 * The status bar's alert: the most recent warning or error not yet acknowledged.
 * @param {Alert[]} alerts
 * @returns {Alert|null}
 */
export function latestUnacknowledged(alerts) {
  let best = null;
  for (const a of alerts) {
    if (a.acknowledged || LEVELS[a.level] < LEVELS.warning) continue;
    if (!best || a.last_s > best.last_s || (a.last_s === best.last_s && LEVELS[a.level] > LEVELS[best.level])) best = a;
  }
  return best;
}

export class AlertsPanel {
  /**
   * @param {Command} command sends a command (over the websocket, else REST)
   * @param {(node: string) => void} openLog show a node's log
   */
  constructor(command, openLog) {
    this.command = command;
    this.openLog = openLog;
    /** @type {Alert[]} */
    this.alerts = [];
    /** @type {Set<string>} alerts whose detail is shown */
    this.open = new Set();
    byId("alerts-ack-all").addEventListener("click", () => this.acknowledge(null));
    byId("alert-chip-ack").addEventListener("click", () => this.acknowledgeLatest());
    byId("alert-chip-open").addEventListener("click", () => this.reveal());
  }

  /** Acknowledge `key` (every alert: null), over the socket or REST. @param {string|null} key */
  acknowledge(key) {
    this.command({ type: "ack_alert", key }, (reason) => toast(`acknowledge: ${reason}`, true));
  }

  acknowledgeLatest() {
    const latest = latestUnacknowledged(this.alerts);
    if (latest) this.acknowledge(latest.key);
  }

  /** Show the status bar's alert in the panel (the Drive view, unfolded, scrolled, flashed). */
  reveal() {
    const latest = latestUnacknowledged(this.alerts);
    document.querySelector('.view-tab[data-view="drive"]')?.dispatchEvent(new MouseEvent("click"));
    const panel = byId("panel-alerts");
    if (panel.classList.contains("collapsed")) panel.querySelector(".collapse")?.dispatchEvent(new MouseEvent("click"));
    if (latest) {
      this.open.add(latest.key);
      this.show(this.alerts);
      panel.querySelector(`li[data-key="${CSS.escape(latest.key)}"]`)?.scrollIntoView({ block: "nearest" });
    }
    panel.scrollIntoView({ block: "nearest" });
    panel.classList.add("flash");
    setTimeout(() => panel.classList.remove("flash"), 900);
  }

  /** @param {Alert} alert */
  item(alert) {
    const li = document.createElement("li");
    li.className = `alert ${alert.level}${alert.active ? " active" : ""}${alert.acknowledged ? "" : " unacked"}`;
    li.dataset.key = alert.key;
    li.title = `${alert.source} · ${alert.key}${alert.active ? "" : " · over"}`;
    const level = document.createElement("span");
    level.className = "alert-level";
    level.textContent = alert.level;
    const text = document.createElement("span");
    text.className = "alert-text";
    text.textContent = alert.message;
    const side = document.createElement("span");
    side.className = "alert-side";
    if (alert.count > 1) {
      const count = document.createElement("span");
      count.className = "alert-count";
      count.textContent = `×${alert.count}`;
      count.title = `${alert.count} times since ${clock(alert.first_s)}`;
      side.append(count);
    }
    const time = document.createElement("span");
    time.className = "alert-time dim";
    time.textContent = clock(alert.last_s);
    side.append(time);
    if (!alert.acknowledged) {
      const ack = document.createElement("button");
      ack.className = "btn btn-small alert-ack";
      ack.textContent = "✓";
      ack.title = "acknowledge";
      ack.dataset.action = "ack";
      ack.addEventListener("click", (ev) => { ev.stopPropagation(); this.acknowledge(alert.key); });
      side.append(ack);
    }
    li.append(level, text, side);
    const node = alert.key.startsWith("node:") ? alert.key.slice(5) : null;
    if (alert.detail || node) {
      li.style.cursor = "pointer";
      li.addEventListener("click", () => {
        if (this.open.has(alert.key)) this.open.delete(alert.key); else this.open.add(alert.key);
        this.show(this.alerts);
      });
    }
    if (this.open.has(alert.key)) {
      if (alert.detail) {
        const pre = document.createElement("pre");
        pre.className = "alert-detail";
        pre.textContent = alert.detail;
        li.append(pre);
      }
      if (node) {
        const links = document.createElement("div");
        links.className = "alert-links";
        const open = document.createElement("button");
        open.type = "button";
        open.textContent = `open the ${node} log`;
        open.addEventListener("click", (ev) => { ev.stopPropagation(); this.openLog(node); });
        links.append(open);
        li.append(links);
      }
    }
    return li;
  }

  /** @param {Alert[]} alerts */
  show(alerts) {
    this.alerts = alerts;
    const list = byId("alerts-list");
    const active = alerts.filter((a) => a.active).length;
    const unacked = alerts.filter((a) => !a.acknowledged).length;
    byId("alerts-count").textContent = alerts.length ? `${unacked} new · ${active} active · ${alerts.length} in all` : "";
    /** @type {HTMLButtonElement} */ (byId("alerts-ack-all")).disabled = unacked === 0;
    if (!alerts.length) {
      list.innerHTML = '<li class="dim empty">no alerts</li>';
    } else {
      list.replaceChildren(...alerts.slice().reverse().map((a) => this.item(a)));
    }
    this.showChip(latestUnacknowledged(alerts));
  }

  /** @param {Alert|null} latest */
  showChip(latest) {
    const chip = byId("alert-chip");
    chip.classList.toggle("hidden", !latest);
    if (!latest) return;
    chip.className = `alert-chip ${latest.level}`;
    chip.dataset.key = latest.key;
    const text = byId("alert-chip-open");
    text.textContent = `${latest.message}${latest.count > 1 ? ` ×${latest.count}` : ""}`;
    text.title = `${latest.source} · ${clock(latest.last_s)} · click: show in the alerts panel`;
  }

  /** @returns {FrameHandlers} */
  handlers() {
    return { alerts: (m) => this.show(m.alerts) };
  }
}

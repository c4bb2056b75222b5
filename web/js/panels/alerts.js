// Alerts panel: what went wrong (server faults, node crashes, refused goals, LCM drops), the
// newest first, active ones highlighted; the count of repeats and when it last happened.

import { byId } from "../dom.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").Alert} Alert */

/** @param {Alert} alert */
function item(alert) {
  const li = document.createElement("li");
  li.className = `alert ${alert.level}${alert.active ? " active" : ""}`;
  li.dataset.key = alert.key;
  const when = alert.last_s === null ? "" : new Date(alert.last_s * 1000).toISOString().slice(11, 19);
  const level = document.createElement("span");
  level.className = "alert-level";
  level.textContent = alert.level;
  const text = document.createElement("span");
  text.className = "alert-text";
  text.textContent = alert.message + (alert.count > 1 ? ` ×${alert.count}` : "");
  const time = document.createElement("span");
  time.className = "alert-time dim";
  time.textContent = when;
  li.title = `${alert.source} · ${alert.key}`;
  li.append(level, text, time);
  return li;
}

/** @param {Alert[]} alerts */
function showAlerts(alerts) {
  const list = byId("alerts-list");
  const active = alerts.filter((a) => a.active).length;
  byId("alerts-count").textContent = alerts.length ? `${active} active · ${alerts.length} in all` : "";
  if (!alerts.length) {
    list.innerHTML = '<li class="dim">no alerts</li>';
    return;
  }
  list.replaceChildren(...alerts.slice().reverse().map(item));
}

export class AlertsPanel {
  /** @returns {FrameHandlers} */
  handlers() {
    return { alerts: (m) => showAlerts(m.alerts) };
  }
}

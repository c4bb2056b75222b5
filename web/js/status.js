// Top bar and status bar: connection, pose readout, mission / SLAM state, channel rates, nodes.

import { post, toast } from "./api.js";

// Channels shown first in the status bar, in this order; any others follow.
const MAIN_CHANNELS = ["LIDAR", "MBOT_ODOMETRY", "SLAM_POSE", "SLAM_MAP", "TRUE_POSE", "WHEEL_TELEMETRY", "CONTROLLER_PATH"];
// Channels that should always carry traffic when the bot is up (red at 0 Hz); the others are
// sent on change (a path, a status) and are only dimmed.
const PERIODIC = new Set(["LIDAR", "MBOT_ODOMETRY", "WHEEL_TELEMETRY", "MBOT_ENCODERS", "MBOT_IMU"]);
const $ = (id) => document.getElementById(id);

export function showConnection(state, detail = "") {
  const el = $("conn");
  el.dataset.state = state;
  el.className = state === "connected" ? "pill pill-ok" : "pill pill-bad";
  el.textContent = state === "connected" ? "connected" : state === "reconnecting" ? `reconnecting${detail}` : "connecting…";
  document.body.classList.toggle("offline", state !== "connected");
}

const fmt = (v, n = 2) => (Number.isFinite(v) ? v.toFixed(n) : "—");

export function showPose(src, p) {
  $("pose-x").textContent = p ? `${fmt(p.x)} m` : "—";
  $("pose-y").textContent = p ? `${fmt(p.y)} m` : "—";
  $("pose-th").textContent = p ? `${fmt((p.theta * 180) / Math.PI, 1)}°` : "—";
  $("pose-src").textContent = src ? `(${src})` : "";
}

export function showStatus(status) {
  if (!status) return;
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
  $("slam-mode").textContent = slam && slam.mode !== undefined && slam.mode !== null ? String(slam.mode) : "—";
  const plan = status.planner;
  $("plan").textContent = plan ? `${plan.result}${Number.isFinite(plan.path_length_m) && plan.path_length_m > 0 ? ` ${plan.path_length_m.toFixed(2)} m` : ""}` : "—";
  $("plan").title = plan ? `${plan.message || ""} (${plan.num_waypoints} waypoints, ${plan.plan_time_ms} ms, ${plan.replans} replans)` : "";
  const g = status.guidance;
  $("guidance").textContent = g ? `${g.state}${Number.isFinite(g.distance_to_goal_m) ? ` ${g.distance_to_goal_m.toFixed(2)} m` : ""}` : "—";
  $("guidance").title = g ? `${g.message || ""} (cross-track ${g.cross_track_m} m, ${g.recoveries} recoveries)` : "";
}

export function showRates(rates) {
  const box = $("rates");
  const ch = rates.channels || {};
  const live = (n) => ch[n] > 0;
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

function uptime(s) {
  if (!Number.isFinite(s)) return "—";
  if (s < 60) return `${Math.round(s)} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

// `nodes` frames come on change only, so running nodes' uptimes are advanced here, in place
// (rebuilding the rows would swallow clicks on their buttons).
export function tickUptimes(age_s) {
  document.querySelectorAll("#nodes-body td.up[data-running='1']").forEach((td) => {
    td.textContent = uptime(Number(td.dataset.base) + age_s);
  });
}

export function showNodes(nodes) {
  const body = $("nodes-body");
  if (!nodes || nodes.length === 0) {
    body.innerHTML = '<tr><td colspan="6" class="dim">no nodes reported</td></tr>';
    return;
  }
  body.replaceChildren(...nodes.map((n) => {
    const tr = document.createElement("tr");
    tr.dataset.node = n.name;
    const cells = [n.name, null, n.pid ?? "—", n.restarts ?? 0, uptime(n.uptime_s)];
    for (const c of cells) {
      const td = document.createElement("td");
      if (c === null) {
        const b = document.createElement("span");
        b.className = `badge ${n.state}`;
        b.textContent = n.state + (n.last_exit_code !== null && n.last_exit_code !== undefined && n.state !== "running" ? ` (${n.last_exit_code})` : "");
        td.appendChild(b);
      } else td.textContent = String(c);
      tr.appendChild(td);
    }
    const upCell = tr.lastChild;
    upCell.className = "up";
    upCell.dataset.base = String(n.uptime_s ?? 0);
    upCell.dataset.running = n.state === "running" && Number.isFinite(n.uptime_s) ? "1" : "0";
    const acts = document.createElement("td");
    acts.className = "acts";
    for (const a of ["start", "stop", "restart"]) {
      const b = document.createElement("button");
      b.className = "btn btn-small";
      b.textContent = a === "start" ? "▶" : a === "stop" ? "■" : "↻";
      b.title = `${a} ${n.name}`;
      b.dataset.action = a;
      b.addEventListener("click", async () => {
        try { await post(`/api/nodes/${encodeURIComponent(n.name)}/${a}`); toast(`${a} ${n.name}`); }
        catch (err) { toast(`${a} ${n.name}: ${err.detail || err.message}`, true); }
      });
      acts.appendChild(b);
    }
    tr.appendChild(acts);
    return tr;
  }));
}

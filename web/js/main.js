// Dashboard entry point: one websocket, one store, the panels wired to it.

import { del, get, post, toast } from "./api.js";
import { MapFrames } from "./mapgrid.js";
import { MapView } from "./mapview.js";
import { PidPanel } from "./pid.js";
import { PolarPlot } from "./polar.js";
import { Store } from "./state.js";
import { showConnection, showNodes, showPose, showRates, showStatus, tickUptimes } from "./status.js";
import { Teleop } from "./teleop.js";
import { Link, wsUrl } from "./ws.js";

const $ = (id) => document.getElementById(id);
const store = new Store();
const frames = new MapFrames();
const link = new Link(wsUrl());

async function setGoal(x, y, theta) {
  const body = { x, y };
  if (theta !== null && theta !== undefined) body.theta = theta;
  try {
    const r = await post("/api/goal", body);
    store.goal = (r && r.goal) || { x, y, theta: theta ?? null }; // a `goal` frame follows
    mapView.invalidate();
    toast(`goal ${x.toFixed(2)}, ${y.toFixed(2)}${theta !== null && theta !== undefined ? `, ${((theta * 180) / Math.PI).toFixed(0)}°` : ""}`);
  } catch (err) {
    toast(`goal refused: ${err.detail || err.message}`, true);
  }
}

function setPose(x, y, theta) {
  if (!link.send({ type: "set_pose", x, y, theta })) { toast("not connected", true); return; }
  store.clearTraces(); // the server starts the trajectories over too
  toast(`pose estimate ${x.toFixed(2)}, ${y.toFixed(2)}, ${((theta * 180) / Math.PI).toFixed(0)}°`);
  selectMode("goal");
}

function addWaypoint(x, y, theta) {
  store.draft.push({ x, y, theta: theta ?? null });
  showDraft();
}

function showDraft() {
  const n = store.draft.length;
  $("wp-count").textContent = `${n} waypoint${n === 1 ? "" : "s"}`;
  $("wp-run").disabled = n === 0;
  mapView.invalidate();
}

async function runWaypoints() {
  if (!store.draft.length) return;
  const waypoints = store.draft.map((w) => (w.theta === null ? { x: w.x, y: w.y } : w));
  try {
    const m = await post("/api/missions", { kind: "waypoints", waypoints, return_home: $("wp-home").checked });
    toast(`mission ${m.id}: ${waypoints.length} waypoints`);
    store.draft = [];
    showDraft();
    selectMode("goal");
  } catch (err) {
    toast(`mission refused: ${err.detail || err.message}`, true);
  }
}

const mapView = new MapView($("map"), store, frames, {
  setGoal,
  setPose,
  addWaypoint,
  onCursor: (p) => {
    const v = p ? frames.map.valueAt(p[0], p[1]) : null;
    $("map-cursor").textContent = p ? `${p[0].toFixed(2)}, ${p[1].toFixed(2)} m${v === null ? "" : ` · ${v}`}` : "";
  },
  onFollowChange: (on) => $("btn-follow").classList.toggle("active", on),
});
const polar = new PolarPlot($("polar"));
const pid = new PidPanel(document.querySelector(".panel-pid"));
new Teleop(document.querySelector(".panel-teleop"), {
  velocity: (vx, wz) => link.send({ type: "velocity", vx, wz }) || post("/api/velocity", { vx, wz }).catch(() => {}),
  stop: () => link.send({ type: "stop" }) || post("/api/stop").catch(() => {}),
});

const HINTS = {
  goal: "<b>click</b> goal · <b>drag</b> goal + heading · <b>right/middle-drag</b> or <b>shift-drag</b> pan · <b>wheel</b> zoom · <b>F</b> fit",
  waypoints: "<b>click</b> add a waypoint · <b>drag</b> with heading · <b>Run</b> sends the mission · <b>right/middle-drag</b> or <b>shift-drag</b> pan · <b>Esc</b> done",
  pose: "<b>drag</b> from the robot's position toward its heading to set the pose estimate · <b>right/middle-drag</b> or <b>shift-drag</b> pan · <b>Esc</b> cancel",
};

function selectMode(mode) {
  mapView.mode = mode;
  for (const m of ["goal", "waypoints", "pose"]) $(`mode-${m}`).classList.toggle("active", mode === m);
  $("wp-bar").classList.toggle("hidden", mode !== "waypoints" && store.draft.length === 0);
  $("map-hint").innerHTML = HINTS[mode];
}

// toolbar
$("mode-goal").addEventListener("click", () => selectMode("goal"));
$("mode-pose").addEventListener("click", () => selectMode("pose"));
$("mode-waypoints").addEventListener("click", () => { selectMode("waypoints"); showDraft(); });
$("wp-run").addEventListener("click", runWaypoints);
$("wp-undo").addEventListener("click", () => { store.draft.pop(); showDraft(); });
$("wp-clear").addEventListener("click", () => { store.draft = []; showDraft(); selectMode(mapView.mode); });
$("btn-explore").addEventListener("click", async () => {
  try { const m = await post("/api/missions", { kind: "explore" }); toast(`exploring (mission ${m.id})`); }
  catch (err) { toast(`explore refused: ${err.detail || err.message}`, true); }
});
$("btn-cancel-mission").addEventListener("click", async () => {
  const m = store.status && store.status.mission;
  if (!m) return;
  try { await del(`/api/missions/${encodeURIComponent(m.id)}`); toast(`mission ${m.id} cancelled`); }
  catch (err) { toast(`cancel: ${err.detail || err.message}`, true); }
});
$("btn-fit").addEventListener("click", () => { mapView.autoFit = true; mapView.fit(); });
$("btn-follow").addEventListener("click", () => {
  mapView.follow = !mapView.follow;
  $("btn-follow").classList.toggle("active", mapView.follow);
  mapView.invalidate();
});
$("btn-cancel-goal").addEventListener("click", async () => {
  try { await del("/api/goal"); store.goal = null; mapView.invalidate(); } catch (err) { toast(`clear goal: ${err.detail || err.message}`, true); }
});
document.querySelectorAll("#layers input").forEach((cb) => {
  mapView.layers[cb.dataset.layer] = cb.checked;
  cb.addEventListener("change", () => { mapView.layers[cb.dataset.layer] = cb.checked; mapView.invalidate(); });
});
window.addEventListener("keydown", (ev) => {
  if (ev.target && ev.target.tagName === "INPUT" && ev.target.type !== "range" && ev.target.type !== "checkbox") return;
  if (ev.code === "KeyF") { mapView.autoFit = true; mapView.fit(); }
  if (ev.code === "Escape") { mapView.gesture = null; selectMode("goal"); mapView.invalidate(); }
});

// The export menu closes after a choice or a click elsewhere.
document.addEventListener("click", (ev) => {
  document.querySelectorAll("details.menu[open]").forEach((d) => {
    if (!(ev.target instanceof Node) || !d.contains(ev.target) || ev.target.closest("a")) d.open = false;
  });
});

// A clicked button gives the focus back, so that the space bar means STOP, not "press it again".
document.addEventListener("click", (ev) => {
  const b = ev.target instanceof Element ? ev.target.closest("button") : null;
  if (b) b.blur();
});

// websocket
link.on("_connecting", ({ attempt }) => showConnection(attempt ? "reconnecting" : "connecting", attempt ? ` (${attempt})` : ""));
link.on("_open", () => { showConnection("connected"); store.clearTraces(); });
link.on("_close", () => showConnection("reconnecting"));
link.on("_binary", (buf) => frames.push(buf));
frames.onUpdate = (kind) => {
  $("map-empty").classList.add("hidden");
  if (kind === "map") mapView.onMapUpdate(); else mapView.invalidate();
};

const PROTOCOL_VERSION = 1; // docs/ws-protocol.md
link.on("hello", (m) => {
  document.body.dataset.wsVersion = m.version;
  if (m.version !== PROTOCOL_VERSION) toast(`server speaks /ws protocol ${m.version}, this page ${PROTOCOL_VERSION}: reload`, true);
});
link.on("pose", (m) => {
  store.setPose(m);
  mapView.invalidate();
});
link.on("trajectory", (m) => { store.setTrajectory(m.source, m.points || []); mapView.invalidate(); });
const scanTimes = [];
link.on("scan", (m) => {
  store.scan = m;
  store.scanCount += 1;
  polar.update(m);
  const n = m.ranges.filter((r) => r > 0).length;
  const now = performance.now();
  scanTimes.push(now);
  while (scanTimes.length > 1 && now - scanTimes[0] > 3000) scanTimes.shift();
  const hz = scanTimes.length > 1 ? ((scanTimes.length - 1) * 1000) / (now - scanTimes[0]) : 0;
  $("lidar-info").textContent = `${n}/${m.ranges.length} returns · ${hz.toFixed(1)} Hz`;
  mapView.invalidate();
});
link.on("path", (m) => { store.path = m.poses || []; mapView.invalidate(); });
link.on("goal", (m) => { store.goal = m.goal; mapView.invalidate(); });
link.on("wheels", (m) => pid.addSamples(m.samples || []));
link.on("pid", (m) => { store.pid = m.gains; pid.setGains(m.gains); });
link.on("motion", (m) => { store.motion = m; pid.showMotion(m); });
link.on("nodes", (m) => { store.nodes = m.nodes; store.nodesAt = performance.now(); showNodes(m.nodes); });
link.on("rates", (m) => { store.rates = m; showRates(m); });
link.on("status", (m) => {
  store.status = m;
  showStatus(m);
  const active = m.mission && (m.mission.state === "active" || m.mission.state === "pending");
  $("btn-cancel-mission").classList.toggle("hidden", !active);
  mapView.invalidate();
});
link.on("error", (m) => toast(`server: ${m.message}`, true));

// the pose readout at a few Hz (poses arrive at up to 30 Hz per source)
setInterval(() => {
  const [src, p] = store.bestPose();
  showPose(src, p);
  const silent = link.connected && link.lastMessageAt ? (performance.now() - link.lastMessageAt) / 1000 : 0;
  if (silent > 3) $("ws-dropped").textContent = `no data for ${silent.toFixed(0)} s`;
  $("clock").textContent = new Date().toISOString().slice(11, 19) + " UTC";
  if (store.nodes.length) tickUptimes((performance.now() - store.nodesAt) / 1000);
}, 200);

// where the 3D view lives, as the server reports it
get("/api/state").then((s) => {
  const url = s && (s.viz3d_url || (s.viz3d && s.viz3d.url));
  if (url) $("viz3d-link").href = url;
  else $("viz3d-link").href = `http://${location.hostname}:8080`;
}).catch(() => { $("viz3d-link").href = `http://${location.hostname}:8080`; });
pid.reload(false);

link.connect();

// for the browser tests and the curious: window.botlab
window.botlab = { store, frames, mapView, polar, pid, link };

// Dashboard entry point: one store, one websocket, and the panels, each handing the link its
// table of frame handlers (web/js/protocol.js types every frame); the layout (views, panel
// sizes and folds, kept per browser), the theme and the keyboard shortcuts.

import { toast } from "./api.js";
import { commandSender } from "./command.js";
import { control, controlAllowed } from "./control.js";
import { dialogOpen } from "./dialog.js";
import { byId } from "./dom.js";
import { Layout } from "./layout.js";
import { bindLayouts } from "./panels/layouts.js";
import { AlertsPanel } from "./panels/alerts.js";
import { OdometryPanel } from "./panels/calibration.js";
import { LidarPanel } from "./panels/lidar.js";
import { LogViewer } from "./panels/logs.js";
import { Inspector } from "./panels/inspector.js";
import { InterruptedMissions } from "./panels/interrupted.js";
import { MapPanel } from "./panels/map.js";
import { initMaps } from "./panels/maps.js";
import { NodesPanel } from "./panels/nodes.js";
import { PresetsPanel } from "./panels/presets.js";
import { PidPanel, pidHandlers } from "./panels/pid.js";
import { RecordingsPanel } from "./panels/recordings.js";
import { SlamRuns } from "./panels/slamruns.js";
import { StatusPanel, running, showConnection, showPose } from "./panels/status.js";
import { Teleop } from "./panels/teleop.js";
import { TimelinePanel } from "./panels/timeline.js";
import { GyroPanel, UmbmarkPanel } from "./panels/umbmark.js";
import { RunsPanel, TuningPanel } from "./panels/workbench.js";
import * as rest from "./rest.js";
import { Store } from "./state.js";
import { cycleTheme, onThemeChange, themeChoice } from "./theme.js";
import { Link, wsUrl } from "./ws.js";

const store = new Store();
/** @type {Link} */
let link;
// every command, from every panel: over the websocket while it is open, else REST
const command = commandSender({ send: (message) => link.send(message) });

const map = new MapPanel(store, command);
const lidar = new LidarPanel();
const pid = new PidPanel(byId("panel-pid"), () => (store.status && store.status.odometry ? store.status.odometry.track_m : null));
const logs = new LogViewer();
const inspector = new Inspector();
byId("btn-inspect").addEventListener("click", () => inspector.open());
byId("rates").addEventListener("click", (ev) => {
  const rate = /** @type {HTMLElement} */ (ev.target).closest("[data-channel]");
  if (rate) inspector.open(/** @type {HTMLElement} */ (rate).dataset.channel);
});
const alerts = new AlertsPanel(command, (node) => logs.open(node));
const nodes = new NodesPanel(() => running(store.status && store.status.mission), (node) => logs.open(node), (names) => logs.setNodes(names));
const status = new StatusPanel();
const odometry = new OdometryPanel();
const runs = new RunsPanel(byId("panel-runs"));
const tuning = new TuningPanel(byId("panel-tuning"), runs, () => pid.reload(true));
const odometryStatus = () => (store.status ? store.status.odometry : null);
const umbmark = new UmbmarkPanel(byId("panel-umbmark"), odometryStatus);
const gyro = new GyroPanel(byId("panel-gyro"), odometryStatus);
const presets = new PresetsPanel(byId("panel-presets"));
initMaps(() => map.startOver());
const interrupted = new InterruptedMissions();
new Teleop(byId("panel-teleop"), {
  velocity: (vx, wz) => {
    if ((vx || wz) && !controlAllowed(toast)) return; // a zero velocity is a stop
    command({ type: "velocity", vx, wz }, () => {}); // key repeats: no toast per refusal
  },
  stop: () => command({ type: "stop" }, () => {}),
  enabled: () => !control.locked,
});
const timeline = new TimelinePanel({ store, frames: map.frames, view: map.view, polar: lidar.polar, pid });
const slamRuns = new SlamRuns();
const recordings = new RecordingsPanel((name) => slamRuns.open(name));
const layout = new Layout((view) => {
  if (view === "workbench") requestAnimationFrame(() => { pid.resize(); pid.redraw(); runs.resize(); runs.draw(); });
  if (view === "drive") map.view.invalidate();
});

link = new Link(
  wsUrl(),
  [
    timeline.handlers(), map.handlers(), lidar.handlers(), pidHandlers(pid), nodes.handlers(), status.handlers(),
    alerts.handlers(), odometry.handlers(), recordings.handlers(), interrupted.handlers(),
  ],
  {
    connecting: (attempt) => showConnection(attempt ? "reconnecting" : "connecting", attempt ? ` (${attempt})` : ""),
    open: () => { showConnection("connected"); store.clearTraces(); },
    close: () => showConnection("reconnecting"),
    binary: (data) => map.frames.push(data),
  },
);

// the theme: canvases and charts redraw in the new colours
const themeButton = byId("btn-theme");
const showThemeChoice = () => { themeButton.title = `theme: ${themeChoice() === "system" ? "follows the system" : themeChoice()} (T)`; };
showThemeChoice();
onThemeChange(() => { map.view.refreshColours(); lidar.polar.draw(); showThemeChoice(); });
themeButton.addEventListener("click", () => { cycleTheme(); showThemeChoice(); });

// the shortcut overlay, the layout reset, the phone's extra readouts
const help = /** @type {HTMLDialogElement} */ (byId("help"));
byId("btn-help").addEventListener("click", () => help.showModal());
byId("layout-reset").addEventListener("click", () => { layout.reset(); help.close(); });
bindLayouts(layout);
byId("btn-more").addEventListener("click", () => {
  const on = document.body.classList.toggle("show-more");
  byId("btn-more").setAttribute("aria-expanded", String(on));
});

/** @param {KeyboardEvent} ev */
function typing(ev) {
  const t = /** @type {HTMLElement} */ (ev.target);
  if (!t || !t.tagName) return false;
  const input = /** @type {HTMLInputElement} */ (t);
  return (t.tagName === "INPUT" && input.type !== "range" && input.type !== "checkbox") || t.tagName === "TEXTAREA" || t.tagName === "SELECT" || t.isContentEditable;
}

window.addEventListener("keydown", (ev) => {
  if (typing(ev) || ev.ctrlKey || ev.metaKey || ev.altKey || dialogOpen()) return;
  if (ev.key === "?") { ev.preventDefault(); help.showModal(); return; }
  const views = { Digit1: "drive", Digit2: "workbench", Digit3: "calibration" };
  if (ev.code in views) { layout.showView(views[ev.code]); return; }
  if (ev.code === "KeyK") alerts.acknowledgeLatest();
  else if (ev.code === "KeyT") { cycleTheme(); showThemeChoice(); }
  else if (ev.code === "KeyH" && layout.view === "workbench") pid.setHold(!pid.held);
  else if (ev.code === "KeyI") inspector.open();
});

// The export menu closes after a choice or a click elsewhere.
document.addEventListener("click", (ev) => {
  const target = ev.target instanceof Element ? ev.target : null;
  document.querySelectorAll("details.menu[open]").forEach((d) => {
    if (!target || !d.contains(target) || target.closest("a")) /** @type {HTMLDetailsElement} */ (d).open = false;
  });
});

// A clicked button gives the focus back, so that the space bar means STOP, not "press it again".
document.addEventListener("click", (ev) => {
  const b = ev.target instanceof Element ? ev.target.closest("button") : null;
  if (b && !b.closest("dialog")) b.blur();
});

// the pose readout at a few Hz (poses arrive at up to 30 Hz per source)
setInterval(() => {
  const [src, p] = store.bestPose();
  showPose(src, p);
  const silent = link.connected && link.lastMessageAt ? (performance.now() - link.lastMessageAt) / 1000 : 0;
  if (silent > 3) byId("ws-dropped").textContent = `no data for ${silent.toFixed(0)} s`;
  byId("clock").textContent = new Date().toLocaleTimeString([], { hour12: false });
  if (store.nodes.length) nodes.tickUptimes();
}, 200);

// where the 3D view lives, as the server reports it
const viz3d = /** @type {HTMLAnchorElement} */ (byId("viz3d-link"));
rest.getState()
  .then((s) => { viz3d.href = (s && s.viz3d_url) || `http://${location.hostname}:8080`; })
  .catch(() => { viz3d.href = `http://${location.hostname}:8080`; });
pid.reload(false);
runs.refresh();
presets.refresh();
// what the workbench's procedures left (a reloaded page shows the last proposal and UMBmark)
rest.listJobs().then((listed) => {
  const jobs = /** @type {import("./jobs.js").Job[]} */ (listed);
  const last = (/** @type {string[]} */ kinds) => jobs.filter((j) => kinds.includes(j.kind) && j.state === "succeeded").pop();
  const tuned = last(["tuning"]);
  if (tuned) tuning.show(tuned.result.proposal);
  const measured = last(["umbmark", "umbmark_after"]);
  if (measured) umbmark.show(measured.result);
}).catch(() => {});

link.connect();

// for the browser tests and the curious: window.botlab
Object.assign(window, {
  botlab: { store, frames: map.frames, mapView: map.view, polar: lidar.polar, pid, link, alerts, layout, logs, inspector, odometry, timeline, recordings, slamRuns, interrupted, runs, tuning, umbmark, gyro, presets },
});

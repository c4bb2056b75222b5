// Dashboard entry point: one store, one websocket, and the panels, each handing the link its
// table of frame handlers (web/js/protocol.js types every frame).

import { get, post, toast } from "./api.js";
import { control, controlAllowed } from "./control.js";
import { byId } from "./dom.js";
import { AlertsPanel } from "./panels/alerts.js";
import { LidarPanel } from "./panels/lidar.js";
import { MapPanel } from "./panels/map.js";
import * as nodes from "./panels/nodes.js";
import { PidPanel, pidHandlers } from "./panels/pid.js";
import { RecordingsPanel } from "./panels/recordings.js";
import { SlamRuns } from "./panels/slamruns.js";
import * as status from "./panels/status.js";
import { Teleop } from "./panels/teleop.js";
import { TimelinePanel } from "./panels/timeline.js";
import { Store } from "./state.js";
import { Link, wsUrl } from "./ws.js";

/** @typedef {import("./protocol.js").ClientMessage} ClientMessage */

const store = new Store();
/** @type {Link} */
let link;
const send = (/** @type {ClientMessage} */ message) => link.send(message);

const map = new MapPanel(store, send);
const lidar = new LidarPanel();
const pid = new PidPanel(byId("panel-pid"));
new Teleop(byId("panel-teleop"), {
  velocity: (vx, wz) => {
    if ((vx || wz) && !controlAllowed(toast)) return; // a zero velocity is a stop
    return send({ type: "velocity", vx, wz }) || post("/api/velocity", { vx, wz }).catch(() => {});
  },
  stop: () => send({ type: "stop" }) || post("/api/stop").catch(() => {}),
  enabled: () => !control.locked,
});

const timeline = new TimelinePanel({ store, frames: map.frames, view: map.view, polar: lidar.polar, pid });
const slamRuns = new SlamRuns();
const recordings = new RecordingsPanel((name) => slamRuns.open(name));

link = new Link(
  wsUrl(),
  [
    timeline.handlers(), map.handlers(), lidar.handlers(), pidHandlers(pid), nodes.handlers, status.handlers,
    new AlertsPanel().handlers(), recordings.handlers(),
  ],
  {
    connecting: (attempt) => status.showConnection(attempt ? "reconnecting" : "connecting", attempt ? ` (${attempt})` : ""),
    open: () => { status.showConnection("connected"); store.clearTraces(); },
    close: () => status.showConnection("reconnecting"),
    binary: (data) => map.frames.push(data),
  },
);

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
  if (b) b.blur();
});

// the pose readout at a few Hz (poses arrive at up to 30 Hz per source)
setInterval(() => {
  const [src, p] = store.bestPose();
  status.showPose(src, p);
  const silent = link.connected && link.lastMessageAt ? (performance.now() - link.lastMessageAt) / 1000 : 0;
  if (silent > 3) byId("ws-dropped").textContent = `no data for ${silent.toFixed(0)} s`;
  byId("clock").textContent = new Date().toISOString().slice(11, 19) + " UTC";
  if (store.nodes.length) nodes.tickUptimes();
}, 200);

// where the 3D view lives, as the server reports it
const viz3d = /** @type {HTMLAnchorElement} */ (byId("viz3d-link"));
get("/api/state")
  .then((s) => { viz3d.href = (s && s.viz3d_url) || `http://${location.hostname}:8080`; })
  .catch(() => { viz3d.href = `http://${location.hostname}:8080`; });
pid.reload(false);

link.connect();

// for the browser tests and the curious: window.botlab
Object.assign(window, {
  botlab: { store, frames: map.frames, mapView: map.view, polar: lidar.polar, pid, link, timeline, recordings, slamRuns },
});

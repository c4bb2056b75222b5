// Recordings panel: the Record button (POST /api/recordings) with the recording's time and
// size, the folder's disk use against its cap, and every recording of the folder (GET
// /api/recordings) to open for replay (POST /api/replay), download as LCM or MCAP, re-run
// SLAM on (POST /api/recordings/{name}/slam) or delete.

import { errorText, toast } from "../api.js";
import { deleteRecording, listRecordings, openReplay, postRecording } from "../rest.js";
import { byId, el } from "../dom.js";
import { clock } from "./timeline.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").RecordingFrame} RecordingFrame */
/**
 * One recording as GET /api/recordings lists it.
 * @typedef {{name: string, size_bytes: number, start_s: number, duration_s: number, messages: number,
 *   channels: Record<string, {messages: number}>, complete: boolean, stop_reason: string}} Recording
 */

/** @param {number} n bytes */
export function bytes(n) {
  if (!Number.isFinite(n)) return "—";
  if (n < 1e3) return `${n} B`;
  if (n < 1e6) return `${(n / 1e3).toFixed(1)} kB`;
  if (n < 1e9) return `${(n / 1e6).toFixed(1)} MB`;
  return `${(n / 1e9).toFixed(2)} GB`;
}

function build() {
  const head = el("div", { class: "panel-head" }, [
    el("button", { class: "collapse", "aria-label": "collapse recordings", "aria-expanded": "true" }),
    el("h2", {}, ["Recordings"]),
    el("button", { id: "rec-button", class: "btn btn-small rec-button", title: "record every channel of the bus" }, ["● Record"]),
    el("span", { id: "rec-state", class: "num small" }),
    el("span", { id: "rec-usage", class: "dim small", title: "the recordings folder against its cap (recordings_max_bytes)" }),
  ]);
  const table = el("table", { class: "recordings" }, [
    el("thead", {}, [el("tr", {}, ["name", "start", "length", "size", "messages", ""].map((h) => el("th", {}, [h])))]),
    el("tbody", { id: "rec-body" }, [el("tr", {}, [el("td", { colspan: "6", class: "dim" }, ["no recordings"])])]),
  ]);
  const body = el("div", { class: "panel-body" }, [table]);
  const resizer = el("div", { class: "resizer", "aria-hidden": "true", title: "drag to resize" });
  return el("section", { id: "panel-recordings", class: "panel panel-recordings", "data-panel": "recordings" }, [head, body, resizer]);
}

export class RecordingsPanel {
  /** @param {(name: string) => void} runSlam opens the SLAM re-run for a recording */
  constructor(runSlam) {
    this.runSlam = runSlam;
    this.root = build();
    byId("panel-teleop").before(this.root); // a side panel of the drive view, before the layout binds them
    /** @type {RecordingFrame|null} */
    this.frame = null;
    /** @type {Recording[]} */
    this.recordings = [];
    byId("rec-button").addEventListener("click", () => this.toggle());
    this.refresh();
  }

  async toggle() {
    const recording = this.frame && this.frame.recording;
    try {
      const r = await postRecording({ action: recording ? "stop" : "start" });
      toast(recording ? `recorded ${r.name}: ${clock(r.duration_s)}, ${bytes(r.size_bytes)}` : `recording ${r.name}`);
    } catch (err) {
      toast(`record: ${errorText(err)}`, true);
    }
    this.refresh();
  }

  async refresh() {
    try {
      const body = await listRecordings();
      this.recordings = body.recordings;
      this.showList();
    } catch (err) {
      toast(`recordings: ${errorText(err)}`, true);
    }
  }

  /** @param {RecordingFrame} f */
  show(f) {
    const was = this.frame;
    this.frame = f;
    const button = byId("rec-button");
    button.textContent = f.recording ? "■ Stop" : "● Record";
    button.classList.toggle("active", f.recording);
    const state = byId("rec-state");
    state.textContent = f.recording
      ? `${f.name} · ${clock(f.duration_s)} · ${bytes(f.size_bytes)}${f.dropped ? ` · ${f.dropped} dropped` : ""}`
      : f.stop_reason && f.stop_reason !== "stopped" ? `${f.name} stopped: ${f.stop_reason}` : "";
    state.classList.toggle("rec-live", f.recording);
    byId("rec-usage").textContent = `${bytes(f.folder_bytes)} of ${bytes(f.cap_bytes)} · ${bytes(f.disk_free_bytes)} free on disk`;
    if (!was || was.recording !== f.recording || was.name !== f.name || (!f.recording && was.folder_bytes !== f.folder_bytes)) this.refresh();
  }

  showList() {
    const body = byId("rec-body");
    if (!this.recordings.length) {
      body.replaceChildren(el("tr", {}, [el("td", { colspan: "6", class: "dim" }, ["no recordings"])]));
      return;
    }
    body.replaceChildren(...this.recordings.slice().reverse().map((r) => this.row(r)));
  }

  /** @param {Recording} r */
  row(r) {
    const name = encodeURIComponent(r.name);
    const channels = Object.entries(r.channels).map(([c, s]) => `${c}: ${s.messages}`).join("\n");
    const start = r.start_s ? new Date(r.start_s * 1000).toLocaleString() : "—";
    const acts = el("td", { class: "acts" }, [
      this.button("Open", "replay it in the dashboard (control of the robot is off meanwhile)", () => this.open(r.name)),
      el("a", { class: "btn btn-small", href: `api/recordings/${name}/download`, download: r.name, title: "the LCM log (lcm-logplayer, lcm-spy, botlab replay)" }, ["LCM"]),
      el("a", { class: "btn btn-small", href: `api/recordings/${name}/mcap`, download: r.name.replace(/\.[^.]*$/, "") + ".mcap", title: "MCAP for Foxglove" }, ["MCAP"]),
      this.button("SLAM…", "run SLAM on it with other parameters and compare", () => this.runSlam(r.name)),
      this.button("Delete", "delete the log and its index", () => this.remove(r.name)),
    ]);
    const cells = [
      el("td", { class: "rec-name" }, [r.name]),
      el("td", { class: "rec-start", title: "start" }, [start]),
      el("td", { class: "rec-length", title: "length" }, [clock(r.duration_s)]),
      el("td", { class: "rec-size", title: "size" }, [bytes(r.size_bytes)]),
      el("td", { class: "rec-messages", title: "messages" }, [`${r.messages} msgs`]),
    ];
    const tr = el("tr", { "data-name": r.name, title: channels }, [...cells, acts]);
    if (!r.complete) tr.classList.add("incomplete");
    return tr;
  }

  /** @param {string} label @param {string} title @param {() => void} onClick */
  button(label, title, onClick) {
    const b = el("button", { class: "btn btn-small", title }, [label]);
    b.addEventListener("click", onClick);
    return b;
  }

  /** @param {string} name */
  async open(name) {
    try { await openReplay({ name }); toast(`replaying ${name}: control of the robot is off`); }
    catch (err) { toast(`replay: ${errorText(err)}`, true); }
  }

  /** @param {string} name */
  async remove(name) {
    if (!window.confirm(`Delete ${name}?`)) return;
    try { await deleteRecording(name); toast(`deleted ${name}`); }
    catch (err) { toast(`delete: ${errorText(err)}`, true); }
    this.refresh();
  }

  /** @returns {FrameHandlers} */
  handlers() {
    return { recording: (m) => this.show(m) };
  }
}

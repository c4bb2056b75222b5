// Calibration view, odometry part: the factors, track, gyrodometry switch and threshold and the
// gyro bias in force (ODOMETRY_STATUS, in the status frame), a live indicator of the gyro's use
// (lit while the odometry takes the gyro's heading change, with how often it did lately), and a
// form that applies new values on request (POST /api/calibration → ODOMETRY_CONFIG).

import { confirmAction } from "../dialog.js";
import { errorText, toast } from "../api.js";
import { getCalibration, postCalibration } from "../rest.js";
import { byId, find } from "../dom.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").OdometryStatus} OdometryStatus */

const RECENT_S = 10; // the gyro's use is counted over this much of the bot's time
const DEG = 180 / Math.PI;

/** @param {number|null} v @param {number} n */
const fixed = (v, n) => (Number.isFinite(v) ? v.toFixed(n) : "—");

export class OdometryPanel {
  constructor() {
    /** @type {HTMLFormElement} */
    this.form = /** @type {HTMLFormElement} */ (byId("odo-form"));
    this.touched = false;
    /** @type {Array<[number, number]>} (t, gyro_switch_count) of the recent statuses */
    this.switches = [];
    /** @type {OdometryStatus|null} */
    this.status = null;
    this.form.addEventListener("input", () => { this.touched = true; });
    this.form.addEventListener("submit", (ev) => { ev.preventDefault(); this.apply(); });
    byId("odo-reload").addEventListener("click", async () => {
      try { const r = await getCalibration(); if (r.status) this.fill(/** @type {OdometryStatus} */ (/** @type {unknown} */ (r.status)), true); }
      catch (err) { toast(`odometry: ${errorText(err)}`, true); }
    });
  }

  /** @param {string} name */
  input(name) {
    return find(this.form, `[name="${name}"]`, HTMLInputElement);
  }

  /** The form shows what is in force until the user edits it. @param {OdometryStatus} s @param {boolean} [force] */
  fill(s, force = false) {
    if (this.touched && !force) return;
    this.input("c_left").value = fixed(s.c_left, 4);
    this.input("c_right").value = fixed(s.c_right, 4);
    this.input("track_m").value = fixed(s.track_m, 4);
    this.input("gyro_threshold_deg").value = fixed(s.gyro_threshold_rad * DEG, 3);
    this.input("gyrodometry_enabled").checked = s.gyrodometry_enabled;
    this.touched = false;
  }

  /** @param {OdometryStatus|null} s */
  show(s) {
    if (!s) return;
    this.status = s;
    byId("odo-c-left").textContent = fixed(s.c_left, 4);
    byId("odo-c-right").textContent = fixed(s.c_right, 4);
    byId("odo-track").textContent = `${fixed(s.track_m * 1000, 1)} mm`;
    byId("odo-gyro").textContent = s.gyrodometry_enabled ? "on" : "off";
    byId("odo-threshold").textContent = `${fixed(s.gyro_threshold_rad * DEG, 3)}°`;
    byId("odo-bias").textContent = `${fixed(s.gyro_bias_rad_s * DEG, 3)} °/s${s.bias_calibrated ? "" : " (not yet averaged)"}`;
    // the gyro's use: lit now, and how many updates took it over the last RECENT_S
    const led = byId("gyro-led");
    led.classList.toggle("on", s.gyrodometry_enabled && s.gyro_used);
    led.classList.toggle("off-disabled", !s.gyrodometry_enabled);
    if (Number.isFinite(s.t)) {
      if (this.switches.length && s.t < this.switches[this.switches.length - 1][0]) this.switches = [];
      this.switches.push([s.t, s.gyro_switch_count]);
      while (this.switches.length > 1 && s.t - this.switches[0][0] > RECENT_S) this.switches.shift();
    }
    const [t0, n0] = this.switches[0] || [s.t, s.gyro_switch_count];
    const recent = s.gyro_switch_count - n0;
    byId("gyro-use").textContent = !s.gyrodometry_enabled
      ? "gyrodometry off"
      : `the gyro won ${recent} time${recent === 1 ? "" : "s"} in the last ${Math.max(0, s.t - t0).toFixed(0)} s · ${s.gyro_switch_count} in all`;
    this.fill(s);
  }

  async apply() {
    const value = (/** @type {string} */ n) => Number(this.input(n).value);
    const body = {
      c_left: value("c_left"),
      c_right: value("c_right"),
      track_m: value("track_m"),
      gyro_threshold_rad: value("gyro_threshold_deg") / DEG,
      gyrodometry_enabled: this.input("gyrodometry_enabled").checked,
    };
    if (!Object.values(body).every((v) => typeof v === "boolean" || Number.isFinite(v))) { toast("odometry: every field needs a number", true); return; }
    const ok = await confirmAction({
      title: "Apply these odometry settings?",
      body: `c_L ${body.c_left}, c_R ${body.c_right}, track ${body.track_m} m, gyrodometry ${body.gyrodometry_enabled ? "on" : "off"} above ${(body.gyro_threshold_rad * DEG).toFixed(3)}°.\n\nThe bot's odometry uses them from its next update; the pose and the map follow it.`,
      ok: "Apply",
    });
    if (!ok) return;
    try { await postCalibration(body); this.touched = false; toast("odometry settings sent"); }
    catch (err) { toast(`odometry settings refused: ${errorText(err)}`, true); }
  }

  /** @returns {FrameHandlers} */
  handlers() {
    return { status: (m) => this.show(m.odometry) };
  }
}

// LIDAR panel: the latest scan in the robot frame (PolarPlot), its return count and rate.

import { byId, canvasById } from "../dom.js";
import { PolarPlot } from "../polar.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */

export class LidarPanel {
  constructor() {
    this.polar = new PolarPlot(canvasById("polar"));
    /** @type {number[]} arrival times of the last 3 s of scans, ms */
    this.times = [];
  }

  /** @param {import("../protocol.js").ScanFrame} scan */
  show(scan) {
    this.polar.update(scan);
    const n = scan.ranges_m.filter((r) => r > 0).length;
    const now = performance.now();
    this.times.push(now);
    while (this.times.length > 1 && now - this.times[0] > 3000) this.times.shift();
    const span = now - this.times[0];
    const hz = this.times.length > 1 ? ((this.times.length - 1) * 1000) / span : 0;
    byId("lidar-info").textContent = `${n}/${scan.ranges_m.length} returns · ${hz.toFixed(1)} Hz`;
  }

  /** @returns {FrameHandlers} */
  handlers() {
    return { scan: (m) => this.show(m) };
  }
}

// What the dashboard knows, updated from the websocket frames. Views read it when they draw.

export const SOURCES = ["slam", "odometry", "truth"];
const TRACE_MAX = 20000; // points kept per source
const TRACE_MIN_STEP_M = 0.01; // do not store a new trace point closer than this

export class Store {
  constructor() {
    this.poses = { slam: null, odometry: null, truth: null }; // {t, x, y, theta}
    this.traces = { slam: [], odometry: [], truth: [] }; // [[x, y], ...]
    this.scan = null; // {t, ranges, thetas, pose}
    this.path = []; // [[x, y, theta], ...]
    this.goal = null; // {x, y, theta}
    this.nodes = [];
    this.rates = { channels: {}, dropped: {}, ws_dropped: 0 };
    this.status = null;
    this.motion = null;
    this.pid = null;
    this.scanCount = 0;
    this.draft = []; // waypoints being placed: [{x, y, theta|null}]
  }

  // The pose the robot is believed at: SLAM when running, else odometry, else truth.
  bestPose() {
    for (const s of SOURCES) if (this.poses[s]) return [s, this.poses[s]];
    return [null, null];
  }

  setTrajectory(source, points) {
    if (!(source in this.traces)) return;
    const trace = [];
    for (const p of points) {
      const last = trace[trace.length - 1];
      if (!last || Math.hypot(p[1] - last[0], p[2] - last[1]) >= TRACE_MIN_STEP_M) trace.push([p[1], p[2]]);
    }
    this.traces[source] = trace.slice(-TRACE_MAX);
    const p = points[points.length - 1];
    if (p && !this.poses[source]) this.poses[source] = { t: p[0], x: p[1], y: p[2], theta: p[3] };
  }

  setPose(msg) {
    const s = msg.source;
    if (!(s in this.poses)) return;
    this.poses[s] = { t: msg.t, x: msg.x, y: msg.y, theta: msg.theta };
    const trace = this.traces[s];
    const last = trace[trace.length - 1];
    if (!last || Math.hypot(msg.x - last[0], msg.y - last[1]) >= TRACE_MIN_STEP_M) {
      trace.push([msg.x, msg.y]);
      if (trace.length > TRACE_MAX) trace.splice(0, trace.length - TRACE_MAX);
    }
  }

  clearTraces() {
    for (const s of SOURCES) this.traces[s] = [];
  }
}

// What the dashboard knows, updated from the websocket frames. Views read it when they draw.

/** @typedef {import("./protocol.js").Pose2D} Pose2D */
/** @typedef {import("./protocol.js").ScanFrame} ScanFrame */
/** @typedef {import("./protocol.js").StatusFrame} StatusFrame */
/** @typedef {import("./protocol.js").MotionStatus} MotionStatus */
/** @typedef {import("./protocol.js").NodeInfo} NodeInfo */
/** @typedef {"slam"|"odometry"|"truth"} PoseSource */
/** @typedef {{x: number, y: number, theta: number|null}} Waypoint */

/** @type {PoseSource[]} */
export const SOURCES = ["slam", "odometry", "truth"];
const TRACE_MAX = 20000; // points kept per source
const TRACE_MIN_STEP_M = 0.01; // do not store a new trace point closer than this

export class Store {
  constructor() {
    /** @type {Record<PoseSource, Pose2D|null>} */
    this.poses = { slam: null, odometry: null, truth: null };
    /** @type {Record<PoseSource, Array<[number, number]>>} */
    this.traces = { slam: [], odometry: [], truth: [] };
    /** @type {ScanFrame|null} */
    this.scan = null;
    /** @type {Pose2D[]} */
    this.path = [];
    /** @type {Pose2D|null} */
    this.goal = null;
    /** @type {NodeInfo[]} */
    this.nodes = [];
    this.nodesAt = 0; // performance.now() of the last `nodes` frame
    /** @type {StatusFrame|null} */
    this.status = null;
    /** @type {MotionStatus|null} */
    this.motion = null;
    this.scanCount = 0;
    /** @type {Waypoint[]} waypoints being placed */
    this.draft = [];
  }

  /**
   * The pose the robot is believed at: SLAM when running, else odometry, else truth.
   * @returns {[PoseSource|null, Pose2D|null]}
   */
  bestPose() {
    for (const s of SOURCES) if (this.poses[s]) return [s, this.poses[s]];
    return [null, null];
  }

  /**
   * @param {PoseSource} source
   * @param {Array<[number|null, number|null, number|null, number|null]>} points
   */
  setTrajectory(source, points) {
    if (!(source in this.traces)) return;
    /** @type {Array<[number, number]>} */
    const trace = [];
    for (const [, x, y] of points) {
      const last = trace[trace.length - 1];
      if (!last || Math.hypot(x - last[0], y - last[1]) >= TRACE_MIN_STEP_M) trace.push([x, y]);
    }
    this.traces[source] = trace.slice(-TRACE_MAX);
    const p = points[points.length - 1];
    if (p && !this.poses[source]) this.poses[source] = { t: p[0], x: p[1], y: p[2], theta: p[3] };
  }

  /** @param {PoseSource} source @param {Pose2D} pose */
  setPose(source, pose) {
    if (!(source in this.poses)) return;
    this.poses[source] = pose;
    const trace = this.traces[source];
    const last = trace[trace.length - 1];
    if (!last || Math.hypot(pose.x - last[0], pose.y - last[1]) >= TRACE_MIN_STEP_M) {
      trace.push([pose.x, pose.y]);
      if (trace.length > TRACE_MAX) trace.splice(0, trace.length - TRACE_MAX);
    }
  }

  /** @param {boolean} [keepTruth] a new pose estimate: the truth trace stays (its frame is the map's) */
  clearTraces(keepTruth = false) {
    for (const s of SOURCES) if (!(keepTruth && s === "truth")) this.traces[s] = [];
  }

  /** Forget what the server showed (a new view follows: another replay moment, or live). */
  resetView() {
    this.clearTraces();
    this.poses = { slam: null, odometry: null, truth: null };
    this.scan = null;
    this.path = [];
    this.goal = null;
    this.motion = null;
  }
}

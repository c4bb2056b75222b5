// The workbench's procedures are jobs on the server (POST starts one, 202 with the job; GET
// /api/workbench/jobs/{id} follows it). One helper starts a job, polls it and reports its
// progress until it ends; one job runs at a time, so the page keeps the one it follows for the
// Cancel buttons.

import { errorText, toast } from "./api.js";
import { cancelJob, getJob } from "./rest.js";

/**
 * @typedef {Object} Job
 * @property {number} id
 * @property {string} kind
 * @property {"running"|"succeeded"|"failed"|"cancelled"} state
 * @property {number|null} progress 0 … 1, null when not reported
 * @property {string} message
 * @property {any} result
 * @property {string} error
 */

const POLL_MS = 250;

/** @type {Job|null} the job this page started and follows */
let current = null;

/**
 * Start a job and follow it to its end.
 * @param {() => Promise<Object<string, any>>} start the REST call that starts it, e.g.
 *   `() => startStep(body)` (the API declares a job as an object: its fields are `Job`'s)
 * @param {(job: Job) => void} [onUpdate] called with every poll's answer
 * @returns {Promise<Job>} the job once it has ended (any state)
 */
export async function runJob(start, onUpdate) {
  let job = /** @type {Job} */ (await start());
  current = job;
  try {
    if (onUpdate) onUpdate(job);
    while (job.state === "running") {
      await new Promise((resolve) => setTimeout(resolve, POLL_MS));
      job = /** @type {Job} */ (await getJob(job.id));
      if (onUpdate) onUpdate(job);
    }
    return job;
  } finally {
    current = null;
  }
}

/** Ask the job this page follows (if any) to stop; the robot stops. */
export async function cancelCurrent() {
  if (current) await cancelJob(current.id);
}

/** "umbmark 40 % · before: CW square 1 of 2", "step failed: the bot is moving" @param {Job} job */
export function describeJob(job) {
  if (job.state === "running") {
    const pct = job.progress === null ? "" : ` ${Math.round(job.progress * 100)} %`;
    return `${job.kind}${pct}${job.message ? ` · ${job.message}` : ""}`;
  }
  if (job.state === "failed") return `${job.kind} failed: ${job.error}`;
  return `${job.kind} ${job.state}`;
}

/**
 * Run a job for a panel: its updates to `show`, a refusal or a failure as a toast.
 * @param {() => Promise<Object<string, any>>} start the REST call that starts it
 * @param {(job: Job) => void} show
 * @param {string} what names the procedure in a refusal's toast
 * @returns {Promise<Job|null>} the job when it succeeded, else null
 */
export async function followJob(start, show, what) {
  let job;
  try {
    job = await runJob(start, show);
  } catch (err) {
    toast(`${what} refused: ${errorText(err)}`, true);
    return null;
  }
  if (job.state === "succeeded") return job;
  toast(describeJob(job), true);
  return null;
}

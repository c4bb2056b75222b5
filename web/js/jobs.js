// The workbench's procedures are jobs on the server (POST starts one, 202 with the job; GET
// /api/workbench/jobs/{id} follows it). One helper starts a job, polls it and reports its
// progress until it ends; one job runs at a time, so the page keeps the one it follows for the
// Cancel buttons.

import { errorText, get, post, toast } from "./api.js";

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
 * @param {string} path e.g. "/api/workbench/step"
 * @param {unknown} body
 * @param {(job: Job) => void} [onUpdate] called with every poll's answer
 * @returns {Promise<Job>} the job once it has ended (any state)
 */
export async function runJob(path, body, onUpdate) {
  /** @type {Job} */
  let job = await post(path, body);
  current = job;
  try {
    if (onUpdate) onUpdate(job);
    while (job.state === "running") {
      await new Promise((resolve) => setTimeout(resolve, POLL_MS));
      job = await get(`/api/workbench/jobs/${job.id}`);
      if (onUpdate) onUpdate(job);
    }
    return job;
  } finally {
    current = null;
  }
}

/** Ask the job this page follows (if any) to stop; the robot stops. */
export async function cancelCurrent() {
  if (current) await post(`/api/workbench/jobs/${current.id}/cancel`);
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
 * @param {string} path @param {unknown} body @param {(job: Job) => void} show
 * @param {string} what names the procedure in a refusal's toast
 * @returns {Promise<Job|null>} the job when it succeeded, else null
 */
export async function followJob(path, body, show, what) {
  let job;
  try {
    job = await runJob(path, body, show);
  } catch (err) {
    toast(`${what} refused: ${errorText(err)}`, true);
    return null;
  }
  if (job.state === "succeeded") return job;
  toast(describeJob(job), true);
  return null;
}

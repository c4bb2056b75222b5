// Whether this dashboard may command the robot: not while the server replays a recording (the
// `status` frame's `replay`; the server refuses such commands with 409 anyway). While locked,
// every control that would move or configure the robot is disabled; STOP never is.

/** Buttons and inputs that command the robot (selectors). STOP is not among them. */
const CONTROLS = [
  "#mode-goal", "#mode-waypoints", "#mode-pose", "#btn-explore",
  "#panel-teleop .key", "#panel-pid [data-motion]", "#gains button[type=submit]",
  "#interrupted [data-resume]",
];

export const control = {
  locked: false,
  reason: "",
};

/**
 * Lock or unlock the controls.
 * @param {boolean} locked
 * @param {string} [reason] shown as the controls' tooltip
 */
export function setLocked(locked, reason = "") {
  control.locked = locked;
  control.reason = locked ? reason : "";
  for (const selector of CONTROLS) {
    document.querySelectorAll(selector).forEach((el) => {
      const input = /** @type {HTMLButtonElement} */ (el);
      if (locked && !input.disabled) { input.dataset.lockTitle = input.title; input.title = reason; }
      if (!locked && input.dataset.lockTitle !== undefined) { input.title = input.dataset.lockTitle; delete input.dataset.lockTitle; }
      input.disabled = locked;
    });
  }
  document.body.classList.toggle("control-locked", locked);
}

/** False (and a toast) when the controls are locked. @param {(message: string, isError?: boolean) => void} toast */
export function controlAllowed(toast) {
  if (control.locked) toast(control.reason || "control is off", true);
  return !control.locked;
}

// One in-page confirmation dialog (<dialog id="dialog">): asks before an action that cannot be
// taken back (a goal into unknown space, a goal that ends a mission, stopping SLAM).

import { byId } from "./dom.js";

/**
 * @typedef {Object} Question
 * @property {string} title
 * @property {string} body plain text (paragraphs split on blank lines)
 * @property {string} [ok] the confirming button's label
 * @property {boolean} [danger] the confirming button in red
 */

/** @type {Promise<boolean> | null} */
let open = null;

/**
 * Ask; resolves true when the user confirms (OK, Enter), false otherwise (Cancel, Esc).
 * @param {Question} q
 * @returns {Promise<boolean>}
 */
export function confirmAction(q) {
  if (open) return open.then(() => confirmAction(q));
  const dialog = /** @type {HTMLDialogElement} */ (byId("dialog"));
  byId("dialog-title").textContent = q.title;
  const body = byId("dialog-body");
  body.replaceChildren(...q.body.split(/\n\s*\n/).map((text) => {
    const p = document.createElement("p");
    p.textContent = text;
    return p;
  }));
  const ok = byId("dialog-ok");
  ok.textContent = q.ok || "OK";
  ok.className = q.danger ? "btn btn-danger" : "btn btn-primary";
  dialog.returnValue = "";
  open = new Promise((resolve) => {
    dialog.addEventListener("close", () => {
      open = null;
      resolve(dialog.returnValue === "ok");
    }, { once: true });
  });
  dialog.showModal();
  ok.focus();
  return open;
}

/** Whether a modal dialog is open (keyboard shortcuts stand aside). */
export function dialogOpen() {
  // a modal one: the inspector (not modal) leaves the keys to the page
  return [...document.querySelectorAll("dialog[open]")].some((d) => d.matches(":modal"));
}

// The per-node log viewer: the supervisor's tail of a node's output (GET /api/nodes/{name}/log),
// then every new line once a second while it is open, following the end unless told not to.

import { errorText } from "../api.js";
import { getNodeLog } from "../rest.js";
import { byId, inputById } from "../dom.js";

const POLL_MS = 1000;
const MAX_LINES = 4000; // kept in the viewer

export class LogViewer {
  constructor() {
    this.dialog = /** @type {HTMLDialogElement} */ (byId("logs"));
    this.select = /** @type {HTMLSelectElement} */ (byId("logs-node"));
    this.text = byId("logs-text");
    this.node = "";
    this.next = 0; // index of the next line wanted
    /** @type {string[]} */
    this.lines = [];
    /** @type {ReturnType<typeof setTimeout> | null} */
    this.timer = null;
    this.select.addEventListener("change", () => this.open(this.select.value));
    this.dialog.addEventListener("close", () => this.stop());
  }

  /** The nodes to choose from. @param {string[]} names */
  setNodes(names) {
    const current = this.select.value;
    this.select.replaceChildren(...names.map((n) => {
      const o = document.createElement("option");
      o.value = o.textContent = n;
      return o;
    }));
    if (names.includes(current)) this.select.value = current;
  }

  /** Show `node`'s log. @param {string} node */
  open(node) {
    if (![...this.select.options].some((o) => o.value === node)) this.setNodes([...new Set([...[...this.select.options].map((o) => o.value), node])]);
    this.select.value = node;
    byId("logs-title").textContent = "Log";
    if (node !== this.node) {
      this.node = node;
      this.next = 0;
      this.lines = [];
      this.text.textContent = "";
    }
    if (!this.dialog.open) this.dialog.showModal();
    this.stop();
    this.poll();
  }

  stop() {
    if (this.timer) clearTimeout(this.timer);
    this.timer = null;
  }

  async poll() {
    const node = this.node;
    try {
      const r = await getNodeLog(node, { after: this.next, lines: MAX_LINES });
      if (node !== this.node) return;
      if (r.first > this.next && this.lines.length) this.lines.push(`… ${r.first - this.next} lines no longer kept …`);
      if (r.first < this.next) this.lines = []; // the server started over
      this.lines.push(...r.lines);
      if (this.lines.length > MAX_LINES) this.lines.splice(0, this.lines.length - MAX_LINES);
      this.next = r.total;
      byId("logs-state").textContent = `${r.state} · ${r.total} lines`;
      if (r.lines.length || !this.text.textContent) this.render();
    } catch (err) {
      byId("logs-state").textContent = errorText(err);
    }
    if (this.dialog.open && node === this.node) this.timer = setTimeout(() => this.poll(), POLL_MS);
  }

  render() {
    this.text.textContent = this.lines.join("\n") || "(no output yet)";
    if (inputById("logs-follow").checked) this.text.scrollTop = this.text.scrollHeight;
  }
}

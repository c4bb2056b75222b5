// Nodes panel: each supervised worker with its state, pid, restarts and uptime, and buttons
// to start, stop and restart it (POST /api/nodes/{name}/{action}).

import { errorText, post, toast } from "../api.js";
import { byId } from "../dom.js";

/** @typedef {import("../protocol.js").FrameHandlers} FrameHandlers */
/** @typedef {import("../protocol.js").NodeInfo} NodeInfo */

/** @param {number|null} s */
function uptime(s) {
  if (!Number.isFinite(s)) return "—";
  if (s < 60) return `${Math.round(s)} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}

let shownAt = 0; // performance.now() of the last `nodes` frame

// `nodes` frames come on change only, so running nodes' uptimes are advanced here, in place
// (rebuilding the rows would swallow clicks on their buttons).
export function tickUptimes() {
  const age_s = (performance.now() - shownAt) / 1000;
  document.querySelectorAll("#nodes-body td.up[data-running='1']").forEach((td) => {
    const cell = /** @type {HTMLElement} */ (td);
    cell.textContent = uptime(Number(cell.dataset.base) + age_s);
  });
}

/** @param {NodeInfo} n */
function row(n) {
  const tr = document.createElement("tr");
  tr.dataset.node = n.name;
  const cells = [n.name, null, n.pid ?? "—", n.restarts ?? 0, uptime(n.uptime_s)];
  for (const c of cells) {
    const td = document.createElement("td");
    if (c === null) {
      const b = document.createElement("span");
      b.className = `badge ${n.state}`;
      b.textContent = n.state + (n.last_exit_code !== null && n.state !== "running" ? ` (${n.last_exit_code})` : "");
      td.appendChild(b);
    } else td.textContent = String(c);
    tr.appendChild(td);
  }
  const upCell = /** @type {HTMLTableCellElement} */ (tr.lastChild);
  upCell.className = "up";
  upCell.dataset.base = String(n.uptime_s ?? 0);
  upCell.dataset.running = n.state === "running" && Number.isFinite(n.uptime_s) ? "1" : "0";
  const acts = document.createElement("td");
  acts.className = "acts";
  for (const a of ["start", "stop", "restart"]) {
    const b = document.createElement("button");
    b.className = "btn btn-small";
    b.textContent = a === "start" ? "▶" : a === "stop" ? "■" : "↻";
    b.title = `${a} ${n.name}`;
    b.dataset.action = a;
    b.addEventListener("click", async () => {
      try { await post(`/api/nodes/${encodeURIComponent(n.name)}/${a}`); toast(`${a} ${n.name}`); }
      catch (err) { toast(`${a} ${n.name}: ${errorText(err)}`, true); }
    });
    acts.appendChild(b);
  }
  tr.appendChild(acts);
  return tr;
}

/** @param {NodeInfo[]} nodes */
function showNodes(nodes) {
  shownAt = performance.now();
  const body = byId("nodes-body");
  if (nodes.length === 0) {
    body.innerHTML = '<tr><td colspan="6" class="dim">no nodes reported</td></tr>';
    return;
  }
  body.replaceChildren(...nodes.map(row));
}

/** @type {FrameHandlers} */
export const handlers = {
  nodes: (m) => showNodes(m.nodes),
};

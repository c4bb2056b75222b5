// Calibration view, presets: per supervised planner / SLAM / guidance node, the preset in force
// and the seed's beside today's defaults, with what each changes (GET /api/presets); choosing
// one restarts the node with it, after asking (POST /api/presets).

import { errorText, toast } from "../api.js";
import { listPresets, setPreset } from "../rest.js";
import { confirmAction } from "../dialog.js";
import { el, find } from "../dom.js";

/**
 * @typedef {{name: string, changes: Record<string, unknown>}} Preset
 * @typedef {{node: string, process: string, current: string, presets: Preset[]}} NodePresets
 */

/** "step_costs uniform, heuristic chebyshev" @param {Record<string, unknown>} changes */
const describe = (changes) => {
  const items = Object.entries(changes).map(([k, v]) => `${k} ${typeof v === "number" ? Number(v.toPrecision(4)) : String(v)}`);
  return items.length ? items.join(", ") : "today's defaults";
};

export class PresetsPanel {
  /** @param {HTMLElement} root */
  constructor(root) {
    this.root = root;
    find(root, "#presets-reload").addEventListener("click", () => this.refresh());
  }

  async refresh() {
    /** @type {NodePresets[]} */
    let nodes;
    try { nodes = /** @type {NodePresets[]} */ (await listPresets()); } catch (err) { toast(`presets: ${errorText(err)}`, true); return; }
    this.show(nodes);
  }

  /** @param {NodePresets[]} nodes */
  show(nodes) {
    const box = find(this.root, "#presets");
    if (!nodes.length) { box.replaceChildren(el("p", { class: "dim small" }, ["no planner, SLAM or guidance node is supervised by this server"])); return; }
    box.replaceChildren(...nodes.map((n) => {
      const select = /** @type {HTMLSelectElement} */ (el("select", { "data-preset-node": n.node, "aria-label": `${n.node} preset` }, n.presets.map((p) => el("option", { value: p.name }, [p.name]))));
      select.value = n.current;
      const detail = el("p", { class: "small dim preset-detail" }, []);
      const showDetail = () => {
        const p = n.presets.find((x) => x.name === select.value);
        detail.textContent = p ? describe(p.changes) : "";
      };
      showDetail();
      select.addEventListener("change", showDetail);
      const apply = el("button", { class: "btn btn-small", type: "button" }, ["Use…"]);
      apply.addEventListener("click", () => this.choose(n, select.value));
      return el("div", { class: "preset-row" }, [el("strong", { title: `runs in ${n.process}` }, [n.node]), el("span", { class: "small" }, [`in force: ${n.current}`]), select, apply, detail]);
    }));
  }

  /** @param {NodePresets} n @param {string} preset */
  async choose(n, preset) {
    const node = n.node;
    if (preset === n.current) { toast(`${node} already uses ${preset}`); return; }
    const others = n.process.split("+").filter((x) => x !== node);
    const ok = await confirmAction({
      title: `Restart ${node} with the ${preset} preset?`,
      body: `The process ${n.process} stops and starts again, with --preset ${preset} for ${node}${others.length ? ` (${others.join(", ")} restart too)` : ""}.${others.includes("slam") || node === "slam" ? "\n\nSLAM starts a new map (save the current one first if you need it)." : ""}`,
      ok: "Restart",
      danger: node === "slam" || others.includes("slam"),
    });
    if (!ok) return;
    try { this.show(/** @type {NodePresets[]} */ (await setPreset({ node: /** @type {import("../rest.js").PresetChange["node"]} */ (node), preset }))); toast(`${node}: ${preset}`); }
    catch (err) { toast(`preset refused: ${errorText(err)}`, true); }
  }
}

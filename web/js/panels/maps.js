// Saved maps (GET/POST /api/maps): save the current map by name, localize on a saved one,
// start a new map. Each action that changes SLAM's map says what happens to it and asks first.

import { errorText, toast } from "../api.js";
import { deleteMap, listMaps, loadMap, newMap, saveMap } from "../rest.js";
import { confirmAction } from "../dialog.js";
import { byId } from "../dom.js";

/** @typedef {{name: string, width: number, height: number, cell_size_m: number}} SavedMap */

/** @param {HTMLSelectElement} select */
async function refresh(select) {
  try {
    const library = /** @type {{maps: SavedMap[], localizing_on: string|null}} */ (await listMaps());
    const kept = select.value;
    select.replaceChildren(...library.maps.map((m) => {
      const o = document.createElement("option");
      o.value = m.name;
      o.textContent = `${m.name} (${m.width}×${m.height})${m.name === library.localizing_on ? " ← localizing" : ""}`;
      return o;
    }));
    if (library.maps.some((m) => m.name === kept)) select.value = kept;
    byId("map-none").hidden = library.maps.length > 0;
  } catch (err) { toast(`maps: ${errorText(err)}`, true); }
}

/**
 * @param {string} what @param {() => Promise<unknown>} action @param {HTMLSelectElement} select
 */
async function run(what, action, select) {
  try { await action(); toast(what); } catch (err) { toast(`${what}: ${errorText(err)}`, true); }
  await refresh(select);
}

/** @param {() => void} [onNewMap] a new map was started (the map panel starts over and fits) */
export function initMaps(onNewMap = () => {}) {
  const select = /** @type {HTMLSelectElement} */ (byId("map-saved"));
  byId("map-save").addEventListener("click", () => {
    const name = window.prompt("Save the current map as (letters, digits, _ . -):", "map");
    if (!name) return;
    run(`saved map ${name}`, () => saveMap({ name }), select);
  });
  byId("map-load").addEventListener("click", async () => {
    const name = select.value;
    if (!name || !(await confirmAction({ title: `Localize on ${name}?`, body: "SLAM switches to localization only on the saved map: the map it is building now is replaced (save it first to keep it) and stays fixed.", ok: "Localize", danger: true }))) return;
    run(`localizing on ${name}`, () => loadMap(name), select);
  });
  byId("map-delete").addEventListener("click", async () => {
    const name = select.value;
    if (!name || !(await confirmAction({ title: `Delete the saved map ${name}?`, body: "SLAM's current map is not affected.", ok: "Delete", danger: true }))) return;
    run(`deleted ${name}`, () => deleteMap(name), select);
  });
  byId("map-new").addEventListener("click", async () => {
    if (!(await confirmAction({ title: "Start a new map?", body: "SLAM forgets the current map and starts a blank one (full SLAM) with the robot at the origin (0, 0, 0), odometry too. Save the current map first to keep it.", ok: "New map", danger: true }))) return;
    await run("new map started: the robot at the origin", () => newMap(), select);
    onNewMap();
  });
  refresh(select);
}

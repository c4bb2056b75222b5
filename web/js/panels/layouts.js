// Named layouts in the ? overlay: pick one and Switch, Save the current layout under a name,
// Delete, Export the named layouts as a JSON file and Import one (refused with the reason when
// it is not a layouts file).

import { byId } from "../dom.js";

/** @typedef {import("../layout.js").Layout} Layout */

/** @param {Layout} layout */
export function bindLayouts(layout) {
  const names = /** @type {HTMLSelectElement} */ (byId("layout-names"));
  const nameInput = /** @type {HTMLInputElement} */ (byId("layout-name"));
  const file = /** @type {HTMLInputElement} */ (byId("layout-import"));
  const msg = byId("layout-msg");

  /** @param {string} text @param {boolean} [error] */
  const say = (text, error = false) => {
    msg.textContent = text;
    msg.classList.toggle("error", error);
  };

  /** @param {string} [chosen] */
  const list = (chosen) => {
    const all = Object.keys(layout.named()).sort();
    names.replaceChildren(...all.map((n) => new Option(n, n, false, n === chosen)));
    if (!all.length) names.replaceChildren(new Option("no saved layouts", ""));
    names.disabled = !all.length;
    byId("layout-use").toggleAttribute("disabled", !all.length);
    byId("layout-delete").toggleAttribute("disabled", !all.length);
  };
  list();

  byId("layout-save").addEventListener("click", () => {
    const name = nameInput.value.trim();
    const refused = layout.saveAs(name);
    if (refused) { say(refused, true); return; }
    list(name);
    say(`saved "${name}"`);
  });
  byId("layout-use").addEventListener("click", () => {
    if (!names.value) return;
    say(layout.use(names.value) ? `switched to "${names.value}"` : `"${names.value}" is not a layout here`, !layout.named()[names.value]);
  });
  byId("layout-delete").addEventListener("click", () => {
    if (!names.value) return;
    const gone = names.value;
    layout.forget(gone);
    list();
    say(`deleted "${gone}"`);
  });
  byId("layout-export").addEventListener("click", () => {
    if (!Object.keys(layout.named()).length) { say("no saved layouts to export: Save one first", true); return; }
    const url = URL.createObjectURL(new Blob([layout.exportText()], { type: "application/json" }));
    const a = document.createElement("a");
    a.href = url;
    a.download = "botlab-layouts.json";
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 1000);
  });
  file.addEventListener("change", async () => {
    const f = file.files && file.files[0];
    file.value = "";
    if (!f) return;
    const taken = layout.importText(await f.text());
    if ("error" in taken) { say(`${f.name} refused: ${taken.error}`, true); return; }
    list(taken.names[0]);
    say(`imported ${taken.names.length} layout(s): ${taken.names.join(", ")}`);
  });
}

// Typed DOM look-ups shared by the panels.

/** @param {string} id */
export function byId(id) {
  const el = document.getElementById(id);
  if (!el) throw new Error(`no element #${id}`);
  return el;
}

/** @param {string} id */
export const inputById = (id) => /** @type {HTMLInputElement} */ (byId(id));

/** @param {string} id */
export const buttonById = (id) => /** @type {HTMLButtonElement} */ (byId(id));

/** @param {string} id */
export const canvasById = (id) => /** @type {HTMLCanvasElement} */ (byId(id));

/**
 * The first element under `root` matching `selector`, of class `kind` (an error otherwise).
 * @template {Element} [T=HTMLElement]
 * @param {ParentNode} root
 * @param {string} selector
 * @param {new (...args: any[]) => T} [kind] default HTMLElement
 * @returns {T}
 */
export function find(root, selector, kind) {
  const el = root.querySelector(selector);
  const cls = kind || HTMLElement;
  if (!(el instanceof cls)) throw new Error(`no ${cls.name} ${selector}`);
  return /** @type {T} */ (el);
}

/**
 * A new element with attributes (`class`, `id`, `title`, `data-*`, ...) and children.
 * @param {string} tag
 * @param {Record<string, string>} [attrs]
 * @param {Array<Node|string>} [children]
 */
export function el(tag, attrs = {}, children = []) {
  const node = document.createElement(tag);
  for (const [name, value] of Object.entries(attrs)) node.setAttribute(name, value);
  node.append(...children);
  return node;
}

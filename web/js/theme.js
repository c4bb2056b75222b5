// Light and dark themes: the system's (prefers-color-scheme) unless the user picked one (kept in
// this browser). The effective theme is `data-theme` on <html>; the CSS variables follow it and
// the canvases read their colours from them (cssVar) when told of a change (onThemeChange).

const KEY = "botlab.theme";
const CHOICES = /** @type {const} */ (["system", "light", "dark"]);
/** @typedef {typeof CHOICES[number]} ThemeChoice */

const media = window.matchMedia("(prefers-color-scheme: light)");
/** @type {Array<(theme: "light"|"dark") => void>} */
const listeners = [];

/** @returns {ThemeChoice} */
export function themeChoice() {
  const stored = localStorage.getItem(KEY);
  return CHOICES.includes(/** @type {ThemeChoice} */ (stored)) ? /** @type {ThemeChoice} */ (stored) : "system";
}

/** @returns {"light"|"dark"} */
export function effectiveTheme() {
  const choice = themeChoice();
  if (choice === "system") return media.matches ? "light" : "dark";
  return choice;
}

export function applyTheme() {
  const theme = effectiveTheme();
  if (document.documentElement.dataset.theme === theme) return;
  document.documentElement.dataset.theme = theme;
  for (const listener of listeners) {
    try { listener(theme); } catch (err) { console.error("theme listener", err); }
  }
}

/** System, light, dark, system, ...; returns the new choice. */
export function cycleTheme() {
  const next = CHOICES[(CHOICES.indexOf(themeChoice()) + 1) % CHOICES.length];
  if (next === "system") localStorage.removeItem(KEY); else localStorage.setItem(KEY, next);
  applyTheme();
  return next;
}

/** @param {(theme: "light"|"dark") => void} listener called after each change of the effective theme */
export function onThemeChange(listener) {
  listeners.push(listener);
}

/** The current value of a CSS custom property of <html>, e.g. cssVar("--canvas-bg"). @param {string} name */
export function cssVar(name) {
  return getComputedStyle(document.documentElement).getPropertyValue(name).trim();
}

/** [r, g, b] of a CSS colour in #rrggbb form (the theme's map colours). @param {string} hex */
export function rgb(hex) {
  const m = /^#([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})$/i.exec(hex.trim());
  return m ? [parseInt(m[1], 16), parseInt(m[2], 16), parseInt(m[3], 16)] : [128, 128, 128];
}

media.addEventListener("change", applyTheme);
applyTheme();

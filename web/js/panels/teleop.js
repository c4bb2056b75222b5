// Teleop: WASD / arrow keys and the on-screen pad, held keys repeat the command at 10 Hz (the
// bot's watchdog stops it after 0.5 s without one), release of all keys sends stop, the space bar
// and the STOP button stop at once.

import { find } from "../dom.js";

/** @typedef {{velocity: (vx: number, wz: number) => unknown, stop: () => unknown, enabled?: () => boolean}} Drive enabled: driving keys work (STOP always does) */

const REPEAT_MS = 100;
/** @type {Record<string, string>} */
const KEYMAP = {
  ArrowUp: "up", KeyW: "up", ArrowDown: "down", KeyS: "down",
  ArrowLeft: "left", KeyA: "left", ArrowRight: "right", KeyD: "right",
};

export class Teleop {
  /** @param {HTMLElement} root @param {Drive} send */
  constructor(root, send) {
    this.root = root;
    this.send = send;
    /** @type {Set<string>} */
    this.held = new Set();
    /** @type {ReturnType<typeof setInterval> | null} */
    this.timer = null;
    this.speed = find(root, "#speed", HTMLInputElement);
    this.turn = find(root, "#turn", HTMLInputElement);
    this.bind();
    this.showSliders();
    const touch = window.matchMedia("(pointer: coarse)").matches;
    find(root, "#teleop-state").textContent = touch
      ? "hold an arrow to drive · release stops"
      : "keys: WASD / arrows · space = STOP";
  }

  /** @param {Event} ev */
  typing(ev) {
    const t = /** @type {HTMLInputElement} */ (ev.target);
    return t && (t.tagName === "INPUT" || t.tagName === "TEXTAREA" || t.tagName === "SELECT" || t.isContentEditable)
      && t.type !== "range" && t.type !== "checkbox";
  }

  bind() {
    window.addEventListener("keydown", (ev) => {
      if (this.typing(ev) || ev.ctrlKey || ev.metaKey || ev.altKey) return;
      if (document.querySelector("dialog[open]")) return;
      if (ev.code === "Space") { ev.preventDefault(); this.stop(); return; }
      const k = KEYMAP[ev.code];
      if (!k || (this.send.enabled && !this.send.enabled())) return;
      ev.preventDefault();
      if (!this.held.has(k)) { this.held.add(k); this.update(); }
    });
    window.addEventListener("keyup", (ev) => {
      const k = KEYMAP[ev.code];
      if (k && this.held.delete(k)) this.update();
    });
    window.addEventListener("blur", () => { if (this.held.size) { this.held.clear(); this.update(); } });
    this.root.querySelectorAll(".key").forEach((el) => {
      const b = /** @type {HTMLElement} */ (el);
      const k = b.dataset.key;
      b.addEventListener("pointerdown", (ev) => {
        if (this.send.enabled && !this.send.enabled()) return;
        ev.preventDefault(); b.setPointerCapture(ev.pointerId); this.held.add(k); this.update();
      });
      const up = () => { if (this.held.delete(k)) this.update(); };
      b.addEventListener("pointerup", up);
      b.addEventListener("pointercancel", up);
    });
    find(this.root, "#btn-stop").addEventListener("click", () => this.stop());
    // the top bar's STOP: in reach on every view and layout without scrolling
    const top = document.getElementById("btn-stop-top");
    if (top) top.addEventListener("click", () => this.stop());
    for (const el of [this.speed, this.turn]) el.addEventListener("input", () => { this.showSliders(); if (this.held.size) this.update(); });
  }

  showSliders() {
    find(this.root, "#speed-val").textContent = Number(this.speed.value).toFixed(2);
    find(this.root, "#turn-val").textContent = Number(this.turn.value).toFixed(1);
  }

  command() {
    const v = Number(this.speed.value), w = Number(this.turn.value);
    const vx = (this.held.has("up") ? v : 0) - (this.held.has("down") ? v : 0);
    const wz = (this.held.has("left") ? w : 0) - (this.held.has("right") ? w : 0);
    return [vx, wz];
  }

  update() {
    this.root.querySelectorAll(".key").forEach((b) => b.classList.toggle("active", this.held.has(/** @type {HTMLElement} */ (b).dataset.key)));
    if (this.held.size === 0) { this.stop(false); return; }
    this.tick();
    if (!this.timer) this.timer = setInterval(() => this.tick(), REPEAT_MS);
  }

  tick() {
    const [vx, wz] = this.command();
    this.send.velocity(vx, wz);
    this.show(vx, wz);
  }

  /** @param {boolean} [flash] */
  stop(flash = true) {
    this.held.clear();
    if (this.timer) { clearInterval(this.timer); this.timer = null; }
    this.root.querySelectorAll(".key").forEach((b) => b.classList.remove("active"));
    this.send.stop();
    this.show(0, 0);
    if (flash) {
      const b = find(this.root, "#btn-stop");
      b.classList.add("flash");
      setTimeout(() => b.classList.remove("flash"), 150);
    }
  }

  /** @param {number} vx @param {number} wz */
  show(vx, wz) {
    find(this.root, "#cmd-v").textContent = vx.toFixed(2);
    find(this.root, "#cmd-w").textContent = wz.toFixed(2);
  }
}

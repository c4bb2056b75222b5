// The /ws client: JSON text frames dispatched by `type` through a table of per-panel handlers,
// binary map frames, automatic reconnect with capped exponential backoff. See
// docs/ws-protocol.md; the frame types are web/js/protocol.js (generated).

/** @typedef {import("./protocol.js").ServerFrame} ServerFrame */
/** @typedef {import("./protocol.js").ClientMessage} ClientMessage */
/** @typedef {import("./protocol.js").FrameHandlers} FrameHandlers */

/**
 * What the link tells about the connection itself.
 * @typedef {Object} LinkEvents
 * @property {(attempt: number) => void} [connecting]
 * @property {() => void} [open]
 * @property {() => void} [close]
 * @property {(data: ArrayBuffer) => void} [binary] a binary (map) frame
 */

/**
 * One handler table out of the panels' tables: per frame type, every panel's handler.
 * @param {FrameHandlers[]} tables
 * @returns {Map<string, Array<(frame: any) => void>>}
 */
export function dispatchTable(tables) {
  const table = new Map();
  for (const handlers of tables) {
    for (const [type, handler] of Object.entries(handlers)) {
      if (!table.has(type)) table.set(type, []);
      table.get(type).push(handler);
    }
  }
  return table;
}

export class Link {
  /**
   * @param {string} url
   * @param {FrameHandlers[]} tables the panels' handlers
   * @param {LinkEvents} events
   */
  constructor(url, tables, events) {
    this.url = url;
    this.table = dispatchTable(tables);
    this.events = events;
    /** @type {WebSocket | null} */
    this.ws = null;
    this.attempt = 0;
    this.connected = false;
    this.closedByUser = false;
    this.lastMessageAt = 0;
  }

  /** @param {ServerFrame} frame */
  dispatch(frame) {
    for (const handler of this.table.get(frame.type) || []) {
      try { handler(frame); } catch (err) { console.error(`handler for ${frame.type}`, err); }
    }
  }

  connect() {
    const ws = new WebSocket(this.url);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    this.events.connecting?.(this.attempt);
    ws.onopen = () => {
      this.attempt = 0;
      this.connected = true;
      this.events.open?.();
    };
    ws.onmessage = (ev) => {
      this.lastMessageAt = performance.now();
      if (typeof ev.data === "string") {
        let frame;
        try { frame = JSON.parse(ev.data); } catch { return; }
        if (frame && typeof frame.type === "string") this.dispatch(frame);
      } else {
        this.events.binary?.(ev.data);
      }
    };
    ws.onclose = () => {
      this.connected = false;
      this.ws = null;
      this.events.close?.();
      if (this.closedByUser) return;
      const delay = Math.min(5000, 250 * 2 ** this.attempt);
      this.attempt += 1;
      setTimeout(() => this.connect(), delay);
    };
    ws.onerror = () => { /* onclose follows and reconnects */ };
  }

  /** @param {ClientMessage} message @returns {boolean} whether it went out */
  send(message) {
    if (this.ws && this.ws.readyState === WebSocket.OPEN) {
      this.ws.send(JSON.stringify(message));
      return true;
    }
    return false;
  }
}

export function wsUrl() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  return `${proto}//${location.host}/ws`;
}

// The /ws client: JSON text frames dispatched by `type`, binary map frames, automatic reconnect
// with capped exponential backoff. See docs/ws-protocol.md.

export class Link {
  constructor(url) {
    this.url = url;
    this.handlers = new Map();
    this.ws = null;
    this.attempt = 0;
    this.connected = false;
    this.closedByUser = false;
    this.lastMessageAt = 0;
  }

  on(type, fn) {
    if (!this.handlers.has(type)) this.handlers.set(type, []);
    this.handlers.get(type).push(fn);
    return this;
  }

  emit(type, msg) {
    for (const fn of this.handlers.get(type) || []) {
      try { fn(msg); } catch (err) { console.error(`handler for ${type}`, err); }
    }
  }

  connect() {
    const ws = new WebSocket(this.url);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    this.emit("_connecting", { attempt: this.attempt });
    ws.onopen = () => {
      this.attempt = 0;
      this.connected = true;
      this.emit("_open", {});
    };
    ws.onmessage = (ev) => {
      this.lastMessageAt = performance.now();
      if (typeof ev.data === "string") {
        let msg;
        try { msg = JSON.parse(ev.data); } catch { return; }
        if (msg && typeof msg.type === "string") this.emit(msg.type, msg);
      } else {
        this.emit("_binary", ev.data);
      }
    };
    ws.onclose = () => {
      const was = this.connected;
      this.connected = false;
      this.ws = null;
      this.emit("_close", { was });
      if (this.closedByUser) return;
      const delay = Math.min(5000, 250 * 2 ** this.attempt);
      this.attempt += 1;
      setTimeout(() => this.connect(), delay);
    };
    ws.onerror = () => { /* onclose follows and reconnects */ };
  }

  send(msg) {
    if (this.ws && this.ws.readyState === WebSocket.OPEN) {
      this.ws.send(JSON.stringify(msg));
      return true;
    }
    return false;
  }
}

export function wsUrl() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  return `${proto}//${location.host}/ws`;
}

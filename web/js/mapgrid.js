// Occupancy-grid state fed by the binary map frames (docs/ws-protocol.md): header parsing,
// zlib inflate with the browser's DecompressionStream ('deflate' is the zlib format), tiles
// applied to an offscreen image that the map view draws scaled, in the theme's colours.

import { MAP_HEADER_OFFSET, MAP_TAG } from "./protocol.js";
import { cssVar, rgb } from "./theme.js";

/** @typedef {import("./protocol.js").MapHeader} MapHeader */
/** @typedef {{c0: number, r0: number, c1: number, r1: number}} CellBox inclusive */

/** @param {ArrayBuffer} buf */
export function parseFrame(buf) {
  const view = new DataView(buf);
  const tag = view.getUint8(0);
  const headerLen = view.getUint32(1, true);
  const text = new TextDecoder().decode(new Uint8Array(buf, MAP_HEADER_OFFSET, headerLen));
  /** @type {MapHeader} */
  const header = JSON.parse(text);
  const payload = new Uint8Array(buf, MAP_HEADER_OFFSET + headerLen);
  return { tag, header, payload };
}

/** @param {Uint8Array<ArrayBuffer>} bytes @param {string} encoding */
export async function inflate(bytes, encoding) {
  if (encoding !== "zlib") throw new Error(`unknown map encoding ${encoding}`);
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

// The theme's unknown, free and occupied colours, blended by |log-odds|.
function buildMapLut() {
  const UNKNOWN = rgb(cssVar("--map-unknown")), FREE = rgb(cssVar("--map-free")), OCC = rgb(cssVar("--map-occupied"));
  // index = int8 value + 128
  const lut = new Uint32Array(256);
  const le = new Uint8Array(new Uint32Array([1]).buffer)[0] === 1;
  for (let i = 0; i < 256; i++) {
    const v = i - 128;
    const a = Math.min(1, Math.abs(v) / 127);
    const tgt = v < 0 ? FREE : OCC;
    const c = UNKNOWN.map((u, k) => Math.round(u + (tgt[k] - u) * (v < 0 ? Math.sqrt(a) : a)));
    lut[i] = le ? (255 << 24) | (c[2] << 16) | (c[1] << 8) | c[0] : (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | 255;
  }
  return lut;
}

function buildCspaceLut() {
  const lut = new Uint32Array(256);
  const rgba = (r, g, b, a) => (a << 24) | (b << 16) | (g << 8) | r; // little-endian
  lut[0] = 0;
  lut[1] = rgba(239, 68, 68, 110);
  for (let i = 2; i < 256; i++) lut[i] = rgba(245, 158, 11, 55);
  return lut;
}

let MAP_LUT = buildMapLut();
const CSPACE_LUT = buildCspaceLut();

/** The theme changed: the map's colours with it (repaint the layers afterwards). */
export function rebuildColours() {
  MAP_LUT = buildMapLut();
}

export class GridLayer {
  /** @param {number} tag MAP_TAG.MAP or MAP_TAG.CSPACE */
  constructor(tag) {
    this.tag = tag;
    /** @type {MapHeader|null} the header of the last frame applied */
    this.meta = null;
    this.canvas = document.createElement("canvas");
    this.ctx = /** @type {CanvasRenderingContext2D} */ (this.canvas.getContext("2d"));
    /** @type {Int8Array|Uint8Array|null} raw values (Int8Array for the map, Uint8Array for the C-space) */
    this.cells = null;
    this.version = 0;
    /** @type {CellBox|null} bounding box of cells ever non-zero */
    this.known = null;
  }

  /**
   * Apply a frame's tiles; false when it cannot be (a partial frame of an unknown grid).
   * @param {MapHeader} header
   * @param {Uint8Array} raw the tiles' cells, one after the other
   */
  apply(header, raw) {
    const { width, height } = header;
    const fresh = !this.meta || header.full || header.generation !== this.meta.generation;
    if (fresh) {
      if (!header.full) return false; // a tile of a grid whose whole has not arrived
      this.canvas.width = width;
      this.canvas.height = height;
      this.cells = this.tag === MAP_TAG.MAP ? new Int8Array(width * height) : new Uint8Array(width * height);
      this.known = null;
    }
    this.meta = header;
    let offset = 0;
    for (const tile of header.tiles) {
      const n = tile.w * tile.h;
      if (n <= 0) continue;
      if (raw.length < offset + n) throw new Error(`map tiles have ${raw.length} bytes, expected more than ${offset + n}`);
      this.applyTile(tile, raw.subarray(offset, offset + n));
      offset += n;
    }
    this.version += 1;
    return true;
  }

  /**
   * @param {import("./protocol.js").Rect} tile
   * @param {Uint8Array} raw its cells, row-major
   */
  applyTile(tile, raw) {
    const { x0, y0, w, h } = tile;
    const width = this.meta.width;
    const lut = this.tag === MAP_TAG.MAP ? MAP_LUT : CSPACE_LUT;
    const img = this.ctx.createImageData(w, h);
    const px = new Uint32Array(img.data.buffer);
    const src = this.tag === MAP_TAG.MAP ? new Int8Array(raw.buffer, raw.byteOffset, w * h) : raw;
    let kc0 = Infinity, kr0 = Infinity, kc1 = -1, kr1 = -1;
    for (let r = 0; r < h; r++) {
      const rowOff = r * w;
      const cellOff = (y0 + r) * width + x0;
      for (let c = 0; c < w; c++) {
        const v = src[rowOff + c];
        this.cells[cellOff + c] = v;
        px[rowOff + c] = lut[this.tag === MAP_TAG.MAP ? v + 128 : v];
        if (v !== 0) {
          if (c < kc0) kc0 = c;
          if (c > kc1) kc1 = c;
          if (r < kr0) kr0 = r;
          kr1 = r;
        }
      }
    }
    if (kc1 >= 0) {
      const k = this.known;
      const box = { c0: x0 + kc0, r0: y0 + kr0, c1: x0 + kc1, r1: y0 + kr1 };
      this.known = k ? { c0: Math.min(k.c0, box.c0), r0: Math.min(k.r0, box.r0), c1: Math.max(k.c1, box.c1), r1: Math.max(k.r1, box.r1) } : box;
    }
    // Image row r of the canvas holds grid row r (row 0 = lowest y); the view flips y when drawing.
    this.ctx.putImageData(img, x0, y0);
  }

  /** Paint the whole grid again from its cells (new colours). */
  repaint() {
    const m = this.meta;
    if (!m || !this.cells) return;
    const raw = this.tag === MAP_TAG.MAP
      ? new Uint8Array(this.cells.buffer, this.cells.byteOffset, this.cells.length)
      : /** @type {Uint8Array} */ (this.cells);
    const known = this.known;
    this.applyTile({ x0: 0, y0: 0, w: m.width, h: m.height }, raw.slice());
    this.known = known;
    this.version += 1;
  }

  /**
   * Log-odds (map) or class (C-space) at a world point, or null outside the grid.
   * @param {number} x @param {number} y
   */
  valueAt(x, y) {
    if (!this.meta) return null;
    const c = Math.floor((x - this.meta.origin_x_m) / this.meta.cell_size_m);
    const r = Math.floor((y - this.meta.origin_y_m) / this.meta.cell_size_m);
    if (c < 0 || r < 0 || c >= this.meta.width || r >= this.meta.height) return null;
    return this.cells[r * this.meta.width + c];
  }
}

export class MapFrames {
  constructor() {
    this.map = new GridLayer(MAP_TAG.MAP);
    this.cspace = new GridLayer(MAP_TAG.CSPACE);
    /** @type {Promise<void>} */
    this.queue = Promise.resolve();
    this.frames = 0;
    this.fullFrames = 0; // whole-grid frames (on connect, on a new generation)
    this.errors = 0;
    /** @type {(layer: "map"|"cspace") => void} */
    this.onUpdate = () => {};
  }

  repaint() {
    rebuildColours();
    this.map.repaint();
    this.cspace.repaint();
  }

  /**
   * Forget both grids once the frames that came before are applied (a new view follows).
   * @param {() => void} [then] called after
   */
  reset(then = () => {}) {
    this.queue = this.queue.then(() => {
      this.map = new GridLayer(MAP_TAG.MAP);
      this.cspace = new GridLayer(MAP_TAG.CSPACE);
      then();
    });
  }

  /** Frames are applied in arrival order (each inflate is async). @param {ArrayBuffer} buf */
  push(buf) {
    this.queue = this.queue.then(async () => {
      try {
        const { tag, header, payload } = parseFrame(buf);
        const raw = await inflate(payload, header.encoding);
        const layer = tag === MAP_TAG.CSPACE ? this.cspace : this.map;
        if (layer.apply(header, raw)) {
          this.frames += 1;
          if (header.full) this.fullFrames += 1;
          this.onUpdate(layer === this.map ? "map" : "cspace");
        }
      } catch (err) {
        this.errors += 1;
        console.warn("bad map frame", err);
      }
    });
  }
}

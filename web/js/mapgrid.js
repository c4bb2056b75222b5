// Occupancy-grid state fed by the binary map frames: header parsing, zlib inflate with the
// browser's DecompressionStream ('deflate' is the zlib format), rectangles applied to an
// offscreen image that the map view draws scaled.

const KIND_MAP = 1;
const KIND_CSPACE = 2;

export function parseFrame(buf) {
  const view = new DataView(buf);
  const kind = view.getUint8(0);
  const headerLen = view.getUint32(1, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 5, headerLen)));
  const payload = new Uint8Array(buf, 5 + headerLen);
  return { kind, header, payload };
}

export async function inflate(bytes, encoding) {
  if (encoding && encoding !== "zlib") {
    if (encoding === "raw" || encoding === "none") return bytes;
    throw new Error(`unknown map encoding ${encoding}`);
  }
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

// Colours of the dark theme: unknown, free, occupied (RGB).
const UNKNOWN = [22, 27, 36];
const FREE = [54, 64, 82];
const OCC = [236, 241, 248];

function buildMapLut() {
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

const MAP_LUT = buildMapLut();
const CSPACE_LUT = buildCspaceLut();

export class GridLayer {
  constructor(kind) {
    this.kind = kind;
    this.meta = null; // {width, height, origin_x, origin_y, cell_size, t}
    this.canvas = document.createElement("canvas");
    this.ctx = this.canvas.getContext("2d");
    this.cells = null; // raw values (Int8Array for the map, Uint8Array for the C-space)
    this.version = 0;
    this.known = null; // bounding box of cells ever non-zero: {c0, r0, c1, r1} (inclusive)
  }

  apply(header, raw) {
    const { width, height } = header;
    const fresh = !this.meta || header.full || width !== this.meta.width || height !== this.meta.height
      || header.origin_x !== this.meta.origin_x || header.origin_y !== this.meta.origin_y
      || header.cell_size !== this.meta.cell_size;
    if (fresh) {
      if (!header.full && this.meta === null) return false; // a partial frame before any full one
      this.canvas.width = width;
      this.canvas.height = height;
      this.cells = this.kind === KIND_MAP ? new Int8Array(width * height) : new Uint8Array(width * height);
      this.known = null;
    }
    this.meta = {
      width, height, origin_x: header.origin_x, origin_y: header.origin_y,
      cell_size: header.cell_size, t: header.t,
    };
    const x0 = header.x0 ?? 0, y0 = header.y0 ?? 0;
    const w = header.w ?? width, h = header.h ?? height;
    if (w <= 0 || h <= 0) return true;
    if (raw.length < w * h) throw new Error(`map rectangle has ${raw.length} bytes, expected ${w * h}`);
    const lut = this.kind === KIND_MAP ? MAP_LUT : CSPACE_LUT;
    const img = this.ctx.createImageData(w, h);
    const px = new Uint32Array(img.data.buffer);
    const src = this.kind === KIND_MAP ? new Int8Array(raw.buffer, raw.byteOffset, w * h) : raw;
    let kc0 = Infinity, kr0 = Infinity, kc1 = -1, kr1 = -1;
    for (let r = 0; r < h; r++) {
      const rowOff = r * w;
      const cellOff = (y0 + r) * width + x0;
      for (let c = 0; c < w; c++) {
        const v = src[rowOff + c];
        this.cells[cellOff + c] = v;
        px[rowOff + c] = lut[this.kind === KIND_MAP ? v + 128 : v];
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
    this.version += 1;
    return true;
  }

  // Log-odds (map) or class (C-space) at a world point, or null outside the grid.
  valueAt(x, y) {
    if (!this.meta) return null;
    const c = Math.floor((x - this.meta.origin_x) / this.meta.cell_size);
    const r = Math.floor((y - this.meta.origin_y) / this.meta.cell_size);
    if (c < 0 || r < 0 || c >= this.meta.width || r >= this.meta.height) return null;
    return this.cells[r * this.meta.width + c];
  }
}

export class MapFrames {
  constructor() {
    this.map = new GridLayer(KIND_MAP);
    this.cspace = new GridLayer(KIND_CSPACE);
    this.queue = Promise.resolve();
    this.frames = 0;
    this.fullFrames = 0; // whole-grid frames (on connect, on a new grid size or origin)
    this.errors = 0;
    this.onUpdate = () => {};
  }

  // Frames are applied in arrival order (each inflate is async).
  push(buf) {
    this.queue = this.queue.then(async () => {
      try {
        const { kind, header, payload } = parseFrame(buf);
        const raw = await inflate(payload, header.encoding);
        const layer = kind === KIND_CSPACE || header.type === "cspace" ? this.cspace : this.map;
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

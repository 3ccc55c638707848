// A light canvas line plot: a scrolling window of the last seconds (live), or a whole
// series with a cursor (replay). null or NaN leaves a gap; a jump of more than half the range
// (an angle wrapping) lifts the pen.
//
// Live, the plot is drawn incrementally: each draw shifts the data area left by the whole
// pixels the newest row advanced and draws only the new columns (the rows are kept in a
// typed-array ring, so nothing is allocated per frame); everything is redrawn only when the
// canvas is resized. Replay draws the series once into an offscreen canvas and then copies
// it, with the cursor on top.

const LEFT = 44, RIGHT = 8, TOP = 6, BOTTOM = 16;
const LABEL_PERIOD_MS = 500;
const SEAM = 2;  // columns left of the new ones drawn again at each shift  // the time labels of a live plot are redrawn this often
const BACKGROUND = "#fff", GRID = "#ddd", TEXT = "#777";

export class Plot {
  constructor(canvas, { names, colors, yMin, yMax, unit = "°", windowS = 10, capacity = 2048 }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d", { alpha: false });
    this.names = names;
    this.colors = colors;
    this.yMin = yMin;
    this.yMax = yMax;
    this.unit = unit;
    this.windowS = windowS;
    this.capacity = capacity;
    this.width = names.length;
    this.ring = new Float64Array(capacity * (1 + this.width));  // rows [t, v0, v1, ...]
    this.head = 0;        // rows pushed so far
    this.drawn = 0;       // rows drawn so far
    this.edgeT = 0;       // sample time (s) at the right edge of the data area
    this.lastLabels = -Infinity;
    this.full = true;     // redraw everything at the next draw
    this.series = null;   // replay: { t, cols } and its drawing
    this.cursorT = null;
    this.dirty = true;
    if (typeof ResizeObserver !== "undefined") {
      new ResizeObserver(() => { this.full = true; this.dirty = true; }).observe(canvas);
    }
  }

  // live: add one row at time t (s): this.width numbers of an array-like, from its offset
  push(t, values, offset = 0) {
    const w = 1 + this.width, at = (this.head % this.capacity) * w;
    this.ring[at] = t;
    for (let k = 0; k < this.width; k++) this.ring[at + 1 + k] = values[offset + k];
    this.head++;
  }

  // replay: the whole series; cols[k][i] is series k at t[i]
  setSeries(t, cols) {
    this.width = cols.length;
    this.series = { t, cols, image: null };
    this.full = true;
    this.dirty = true;
  }

  setCursor(t) {
    if (t !== this.cursorT) { this.cursorT = t; this.dirty = true; }
  }

  draw() {
    if (this.full) this.resize();
    if (this.series) this.drawReplay(); else this.drawLive(performance.now());
  }

  resize() {
    const w = this.canvas.clientWidth || 600;
    if (this.canvas.width !== w) this.canvas.width = w;
    this.w = w;
    this.h = this.canvas.height;
    this.right = w - RIGHT;
    this.pps = (this.right - LEFT) / this.windowS;  // pixels per second of sample time (live)
  }

  Y(v) { return TOP + (1 - (v - this.yMin) / (this.yMax - this.yMin)) * (this.h - TOP - BOTTOM); }

  // -- live -------------------------------------------------------------------------------
  row(i) { return (i % this.capacity) * (1 + this.width); }

  drawLive(now) {
    const newest = this.head - 1;
    if (this.full) {
      this.full = false;
      this.edgeT = newest >= 0 ? this.ring[this.row(newest)] : 0;
      this.frame(this.ctx);
      const first = Math.max(0, this.head - this.capacity);
      this.segments(this.ctx, first, this.head);
      this.drawn = this.head;
      this.labels(now);
      return;
    }
    if (this.head > this.drawn && this.head - this.drawn < this.capacity) {
      const dx = Math.floor((this.ring[this.row(newest)] - this.edgeT) * this.pps);
      if (dx >= this.right - LEFT) { this.full = true; this.drawLive(now); return; }
      if (dx >= 1) {
        this.shift(dx);
        this.drawn = this.head;
      }
    } else if (this.head > this.drawn) {
      this.full = true; this.drawLive(now); return;
    }
    if (now - this.lastLabels >= LABEL_PERIOD_MS) this.labels(now);
  }

  // move the data area dx pixels left, then draw the columns from SEAM pixels before the
  // old right edge anew (clipped: the lines' antialiased edges meet the kept pixels exactly)
  shift(dx) {
    const ctx = this.ctx, h = this.h - BOTTOM, span = this.right - LEFT;
    ctx.drawImage(this.canvas, LEFT + dx, 0, span - dx, h, LEFT, 0, span - dx, h);
    this.edgeT += dx / this.pps;
    const x0 = this.right - dx - SEAM;
    ctx.save();
    ctx.beginPath();
    ctx.rect(x0, 0, this.w - x0, h);
    ctx.clip();
    ctx.fillStyle = BACKGROUND;
    ctx.fillRect(x0, 0, this.w - x0, h);
    this.grid(ctx, x0 - 1);
    // from the last row left of the redrawn columns
    const tFrom = this.edgeT - (dx + SEAM + 1) / this.pps;
    let from = this.drawn - 1;
    while (from > 0 && this.head - from < this.capacity && this.ring[this.row(from)] >= tFrom) from--;
    this.segments(ctx, Math.max(0, from), this.head);
    ctx.restore();
  }

  grid(ctx, x0) {
    ctx.strokeStyle = GRID;
    ctx.lineWidth = 1;
    ctx.beginPath();
    for (let k = 0; k <= 4; k++) {
      const y = this.Y(this.yMin + (k / 4) * (this.yMax - this.yMin));
      ctx.moveTo(x0, y); ctx.lineTo(this.right, y);
    }
    ctx.stroke();
  }

  // the lines through rows [from, to) of the ring, the first series on top
  segments(ctx, from, to) {
    const w = 1 + this.width, ring = this.ring, t0 = this.edgeT - this.windowS;
    for (let k = this.width - 1; k >= 0; k--) {
      this.penStart(ctx, k);
      for (let i = from; i < to; i++) {
        const at = (i % this.capacity) * w, t = ring[at];
        if (t >= t0) this.penTo(ctx, this.right - (this.edgeT - t) * this.pps, ring[at + 1 + k]);
      }
      ctx.stroke();
    }
  }

  labels(now) {
    this.lastLabels = now;
    const ctx = this.ctx, h = this.h;
    ctx.fillStyle = BACKGROUND;
    ctx.fillRect(LEFT, h - BOTTOM, this.w - LEFT, BOTTOM);
    const t1 = this.edgeT;
    this.timeLabels(ctx, t1 - this.windowS, t1);
  }

  // -- replay -----------------------------------------------------------------------------
  drawReplay() {
    if (!this.dirty) return;
    this.dirty = false;
    const s = this.series;
    if (this.full || !s.image) {
      this.full = false;
      s.image = document.createElement("canvas");
      s.image.width = this.w; s.image.height = this.h;
      const ctx = s.image.getContext("2d", { alpha: false });
      const n = s.t.length, t0 = n ? s.t[0] : 0, t1 = n ? s.t[n - 1] : 0;
      this.edgeT = t1;
      this.pps = (this.right - LEFT) / Math.max(t1 - t0, 1e-6);
      this.frame(ctx);
      this.polylines(ctx, s.t, s.cols, t0);
      this.timeLabels(ctx, t0, t1);
    }
    const ctx = this.ctx;
    ctx.drawImage(s.image, 0, 0);
    if (this.cursorT !== null) {
      const x = this.right - (this.edgeT - this.cursorT) * this.pps;
      ctx.strokeStyle = "#000"; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.moveTo(x, TOP); ctx.lineTo(x, this.h - BOTTOM); ctx.stroke();
    }
  }

  polylines(ctx, t, cols, t0) {
    const n = t.length, step = Math.max(1, Math.floor(n / (2 * this.w)));  // ~2 points a pixel
    for (let k = cols.length - 1; k >= 0; k--) {
      this.penStart(ctx, k);
      for (let i = 0; i < n; i += step) this.penTo(ctx, LEFT + (t[i] - t0) * this.pps, cols[k][i]);
      ctx.stroke();
    }
  }

  // -- shared -----------------------------------------------------------------------------
  // the pen of series k's line: a gap (null, NaN) or a jump of more than half the range (an
  // angle wrapping) lifts it
  penStart(ctx, k) {
    ctx.strokeStyle = this.colors[k];
    ctx.lineWidth = 1;
    ctx.beginPath();
    this.down = false;
    this.prev = NaN;
  }

  penTo(ctx, x, v) {
    const gap = v === null || Number.isNaN(v);
    if (gap || Math.abs(v - this.prev) > (this.yMax - this.yMin) / 2) this.down = false;
    if (!gap) {
      const y = this.Y(v);
      if (this.down) ctx.lineTo(x, y); else ctx.moveTo(x, y);
      this.down = true;
    }
    this.prev = gap ? NaN : v;
  }

  // background, grid and y labels
  frame(ctx) {
    ctx.fillStyle = BACKGROUND;
    ctx.fillRect(0, 0, this.w, this.h);
    this.grid(ctx, LEFT);
    ctx.fillStyle = TEXT; ctx.font = "10px sans-serif";
    for (let k = 0; k <= 4; k++) {
      const v = this.yMin + (k / 4) * (this.yMax - this.yMin);
      ctx.fillText(`${Math.round(v)}${this.unit}`, 2, this.Y(v) + 3);
    }
  }

  // the times of the left and right edges, and the names of the series, below the data
  timeLabels(ctx, t0, t1) {
    const h = this.h;
    ctx.font = "10px sans-serif";
    ctx.fillStyle = TEXT;
    ctx.fillText(`${t0.toFixed(1)} s`, LEFT, h - 3);
    ctx.fillText(`${t1.toFixed(1)} s`, this.right - 40, h - 3);
    for (let k = 0; k < this.names.length; k++) {
      ctx.fillStyle = this.colors[k];
      ctx.fillText(this.names[k], LEFT + 80 + 80 * k, h - 3);
    }
  }
}

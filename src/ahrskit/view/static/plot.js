// A light canvas line plot: a scrolling window of the last seconds (live), or a whole
// series with a cursor (replay). Values are plain numbers; null leaves a gap.

export class Plot {
  constructor(canvas, { names, colors, yMin, yMax, unit = "°", windowS = 10 }) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.names = names;
    this.colors = colors;
    this.yMin = yMin;
    this.yMax = yMax;
    this.unit = unit;
    this.windowS = windowS;
    this.t = [];
    this.cols = names.map(() => []);
    this.cursorT = null;
    this.scrolling = true;
    this.dirty = true;
  }

  // live: add one row [t, v0, v1, ...] and forget rows older than the window
  push(row) {
    this.t.push(row[0]);
    for (let k = 0; k < this.cols.length; k++) this.cols[k].push(row[k + 1]);
    const cut = row[0] - this.windowS;
    let drop = 0;
    while (drop < this.t.length && this.t[drop] < cut) drop++;
    if (drop > 256 || (drop > 0 && this.t.length > 4096)) {
      this.t.splice(0, drop);
      for (const c of this.cols) c.splice(0, drop);
    }
    this.dirty = true;
  }

  // replay: the whole series; cols[k][i] is series k at t[i]
  setSeries(t, cols) {
    this.t = t;
    this.cols = cols;
    this.scrolling = false;
    this.dirty = true;
  }

  setCursor(t) {
    if (t !== this.cursorT) { this.cursorT = t; this.dirty = true; }
  }

  draw() {
    if (!this.dirty) return;
    this.dirty = false;
    const c = this.canvas, ctx = this.ctx;
    const w = c.clientWidth || 600;
    if (c.width !== w) c.width = w;
    const h = c.height, left = 44, right = 8, top = 6, bottom = 16;
    ctx.clearRect(0, 0, w, h);
    const n = this.t.length;
    const t1 = n ? this.t[n - 1] : 0;
    const t0 = this.scrolling ? t1 - this.windowS : (n ? this.t[0] : 0);
    const span = Math.max(t1 - t0, 1e-6);
    const X = (t) => left + ((t - t0) / span) * (w - left - right);
    const Y = (v) => top + (1 - (v - this.yMin) / (this.yMax - this.yMin)) * (h - top - bottom);
    ctx.strokeStyle = "#ddd"; ctx.fillStyle = "#777"; ctx.font = "10px sans-serif";
    ctx.lineWidth = 1;
    for (let k = 0; k <= 4; k++) {
      const v = this.yMin + (k / 4) * (this.yMax - this.yMin);
      ctx.beginPath(); ctx.moveTo(left, Y(v)); ctx.lineTo(w - right, Y(v)); ctx.stroke();
      ctx.fillText(`${Math.round(v)}${this.unit}`, 2, Y(v) + 3);
    }
    ctx.fillText(`${t0.toFixed(1)} s`, left, h - 3);
    ctx.fillText(`${t1.toFixed(1)} s`, w - right - 40, h - 3);
    let start = 0;
    while (start < n && this.t[start] < t0) start++;
    const step = Math.max(1, Math.floor((n - start) / (2 * w)));  // ~2 points per pixel
    for (let k = this.cols.length - 1; k >= 0; k--) {  // the first series on top
      const col = this.cols[k];
      ctx.strokeStyle = this.colors[k];
      ctx.beginPath();
      let pen = false, prev = null;
      for (let i = start; i < n; i += step) {
        const v = col[i];
        // a jump of more than half the range (angle wrap) or a gap lifts the pen
        if (v === null || (prev !== null && Math.abs(v - prev) > (this.yMax - this.yMin) / 2)) {
          pen = false;
        }
        if (v !== null) {
          if (pen) ctx.lineTo(X(this.t[i]), Y(v)); else ctx.moveTo(X(this.t[i]), Y(v));
          pen = true;
        }
        prev = v;
      }
      ctx.stroke();
      ctx.fillStyle = this.colors[k];
      ctx.fillText(this.names[k], left + 6 + 62 * k, top + 10);
    }
    if (this.cursorT !== null) {
      ctx.strokeStyle = "#000";
      ctx.beginPath(); ctx.moveTo(X(this.cursorT), top); ctx.lineTo(X(this.cursorT), h - bottom);
      ctx.stroke();
    }
  }
}

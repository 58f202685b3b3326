// Waveforms and style curves drawn on canvases: x is time over the speech's duration.

export const COLOURS = ['#d0542a', '#2a7fd0', '#2aa84a', '#a02ad0', '#d0a02a', '#2ad0c0', '#777', '#d02a80'];

// The waveform's [min, max] peaks, scaled so that the loudest fills the canvas.
export function drawWaveform(canvas, peaks, colour = '#9ab') {
  const g = canvas.getContext('2d');
  const { width, height } = canvas;
  g.clearRect(0, 0, width, height);
  if (!peaks) return;
  g.fillStyle = colour;
  const step = width / peaks.length;
  const scale = 1 / Math.max(1e-4, ...peaks.map(([lo, hi]) => Math.max(-lo, hi)));  // the loudest peak fills the height
  peaks.forEach(([lo, hi], i) => {
    const top = (1 - hi * scale) * height / 2, bottom = (1 - lo * scale) * height / 2;
    g.fillRect(i * step, top, Math.max(step, 1), Math.max(bottom - top, 1));
  });
}

// One line of values (evenly spaced over the width) within [low, high].
export function drawLine(g, values, low, high, colour, dashed = false) {
  const { width, height } = g.canvas;
  g.strokeStyle = colour;
  g.setLineDash(dashed ? [6, 4] : []);
  g.lineWidth = dashed ? 2 : 1.5;
  g.beginPath();
  values.forEach((v, i) => {
    const x = values.length > 1 ? (i / (values.length - 1)) * width : 0;
    const y = height - ((v - low) / (high - low || 1)) * (height - 10) - 5;
    if (i) g.lineTo(x, y); else g.moveTo(x, y);
  });
  g.stroke();
  g.setLineDash([]);
}

// Horizontal marks at the training percentiles {q: value}.
export function drawMarks(g, percentiles, low, high) {
  const { width, height } = g.canvas;
  g.fillStyle = '#999';
  g.font = '10px sans-serif';
  for (const [q, v] of Object.entries(percentiles)) {
    const y = height - ((v - low) / (high - low || 1)) * (height - 10) - 5;
    g.fillRect(0, y, width, 0.5);
    g.fillText(`${q}%`, 2, y - 2);
  }
}

// Size a canvas's drawing buffer to its size on the page (times the pixel ratio), so that text
// keeps its size in CSS pixels at any width; returns the 2D context scaled to CSS pixels.
export function fitCanvas(canvas) {
  const ratio = window.devicePixelRatio || 1;
  const width = Math.max(1, Math.round(canvas.clientWidth * ratio)), height = Math.max(1, Math.round(canvas.clientHeight * ratio));
  if (canvas.width !== width || canvas.height !== height) { canvas.width = width; canvas.height = height; }
  const g = canvas.getContext('2d');
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  return { g, width: canvas.clientWidth, height: canvas.clientHeight, ratio };
}

const AXIS = 44, TITLE = 16, FONT = '11px sans-serif';

// The requested style (dashed) and each take's realised style of the loaded generation, one band
// per channel: the title in a strip of its own above the band's plot, y-axis values at the left,
// the loop range and the playhead. Returns the layout (CSS pixels) for scripts and tests.
export function drawStylePlot(canvas, generation, channels, time, loop) {
  const { g, width, height } = fitCanvas(canvas);
  g.clearRect(0, 0, width, height);
  const layout = { width, height, ratio: canvas.width / Math.max(width, 1), axis: AXIS, bands: [] };
  if (!generation) return layout;
  const seconds = generation.seconds;
  const x = (t) => AXIS + (t / seconds) * (width - AXIS);
  if (loop) {
    g.fillStyle = 'rgba(70,130,200,0.12)';
    g.fillRect(x(loop[0]), 0, x(loop[1]) - x(loop[0]), height);
  }
  const names = Object.keys(generation.requested);
  const band = height / Math.max(names.length, 1);
  g.font = FONT;
  names.forEach((name, c) => {
    const all = [generation.requested[name], ...generation.realised.map((r) => r[name] || [])].flat();
    const saved = Object.values((channels.find((ch) => ch.name === name) || {}).percentiles || {});
    let low = Math.min(...all, ...saved), high = Math.max(...all, ...saved);
    if (!(high > low)) { low -= 1; high += 1; }
    const top = c * band + TITLE, plotHeight = band - TITLE - 6;
    const y = (v) => top + 2 + (plotHeight - 4) * (1 - (v - low) / (high - low));  // 2 px inside the plot: a line at the top is whole
    const line = (values, colour, dashed) => {
      g.strokeStyle = colour;
      g.setLineDash(dashed ? [6, 4] : []);
      g.lineWidth = dashed ? 2 : 1.5;
      g.beginPath();
      values.forEach((v, i) => {
        const px = AXIS + (values.length > 1 ? i / (values.length - 1) : 0) * (width - AXIS);
        if (i) g.lineTo(px, y(v)); else g.moveTo(px, y(v));
      });
      g.stroke();
      g.setLineDash([]);
    };
    const ticks = [low, (low + high) / 2, high];
    g.fillStyle = '#555';
    g.strokeStyle = '#e4e4e4';
    g.lineWidth = 1;
    g.textAlign = 'right';
    g.textBaseline = 'middle';
    for (const v of ticks) {
      g.fillText(Number(v.toPrecision(3)).toString(), AXIS - 4, Math.min(Math.max(y(v), top + 6), top + plotHeight - 6));
      g.beginPath(); g.moveTo(AXIS, y(v)); g.lineTo(width, y(v)); g.stroke();
    }
    g.save();
    g.beginPath();
    g.rect(AXIS, top, width - AXIS, plotHeight + 2);
    g.clip();  // the lines stay in the band's plot, under the title strip
    line(generation.requested[name], '#222', true);
    generation.realised.forEach((r, i) => r[name] && line(r[name], COLOURS[i % COLOURS.length], false));
    g.restore();
    const title = `${name}: requested (dashed), realised per take`;
    g.fillStyle = '#333';
    g.textAlign = 'left';
    g.textBaseline = 'alphabetic';
    g.fillText(title, AXIS, c * band + 12);
    layout.bands.push({ name, title: [c * band, top], plot: [top, top + plotHeight], ticks, titleWidth: g.measureText(title).width });
  });
  g.fillStyle = '#000';
  g.fillRect(x(time), 0, 1.5, height);
  layout.playhead = x(time);
  return layout;
}

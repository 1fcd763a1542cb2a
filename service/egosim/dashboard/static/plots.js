// Plots of the job view on uPlot (vendored): lines over time, and rasters (rows × time, a colour per cell) drawn
// on uPlot's canvas so that every plot shares the same time axis, cursor and frame marker. Colours: Okabe–Ito
// (colour-blind safe) for lines, viridis for magnitudes.

import uPlot from "./vendor/uplot/uPlot.esm.js";

export const OKABE_ITO = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000"];
export const INPUT_COLOR = "#0072B2"; // blue
export const EMBODIMENT_COLOR = "#D55E00"; // vermillion
export const FLAG_COLOR = "rgba(213, 94, 0, 0.22)";
export const EPISODE_COLOR = "#CC79A7"; // reddish purple
const VIRIDIS = [[68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142], [31, 158, 137],
  [53, 183, 121], [109, 205, 89], [180, 222, 44], [253, 231, 37]];
const SYNC = "egosim-job";

export function viridis(f) {
  const x = Math.min(1, Math.max(0, Number.isFinite(f) ? f : 0)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(x));
  const a = VIRIDIS[i], b = VIRIDIS[i + 1], w = x - i;
  return `rgb(${a.map((v, k) => Math.round(v + w * (b[k] - v))).join(",")})`;
}

function themeColors() {
  const css = getComputedStyle(document.documentElement);
  return { text: css.getPropertyValue("--text").trim() || "#1d232b", grid: css.getPropertyValue("--line").trim() || "#d9dde3" };
}

function axes(yLabel, extra = {}) {
  const { text, grid } = themeColors();
  return [
    { label: "session time (s)", stroke: text, grid: { stroke: grid, width: 1 }, ticks: { stroke: grid } },
    { label: yLabel, stroke: text, grid: { stroke: grid, width: 1 }, ticks: { stroke: grid }, size: 64, ...extra },
  ];
}

// Every plot: the shared cursor, a click that seeks, a frame marker, and a record of what it drew (for tests).
function finish(u, el, opts) {
  const marker = document.createElement("div");
  marker.className = "frame-marker";
  marker.setAttribute("aria-hidden", "true");
  u.over.append(marker);
  u.over.addEventListener("click", () => {
    if (u.cursor.left == null || u.cursor.left < 0) return;
    opts.onSeek?.(u.posToVal(u.cursor.left, "x"));
  });
  return {
    u, el,
    mark(time) { marker.style.left = `${u.valToPos(time, "x")}px`; },
    resize(width) { u.setSize({ width, height: u.height }); },
  };
}

export function linePlot(el, { t, columns, values, unit, label, axis, colors = OKABE_ITO, width, height = 180, range,
  bands = [], thresholds = [], onSeek }) {
  const drawn = { points: 0, bands: bands.length };
  const opts = {
    width, height, legend: { show: true, live: true },
    cursor: { sync: { key: SYNC }, drag: { x: false, y: false }, points: { show: false } },
    scales: { x: { time: false, range: opts_range(t) }, y: range ? { range } : { auto: true } },
    axes: axes(`${axis || label} (${unit})`),
    series: [
      { label: "t (s)", value: (u, v) => v == null ? "–" : v.toFixed(2) },
      ...columns.map((name, k) => ({
        label: name, stroke: colors[k % colors.length], width: 1.5, spanGaps: false, points: { show: false },
        value: (u, v) => v == null ? "–" : `${v.toFixed(2)} ${unit}`,
      })),
    ],
    hooks: {
      drawClear: [(u) => {
        const ctx = u.ctx;
        ctx.save();
        ctx.fillStyle = FLAG_COLOR;
        for (const [a, b] of bands) {
          const x0 = u.valToPos(a, "x", true), x1 = Math.max(u.valToPos(b, "x", true), x0 + 2);
          ctx.fillRect(x0, u.bbox.top, x1 - x0, u.bbox.height);
        }
        ctx.restore();
      }],
      draw: [(u) => {
        const ctx = u.ctx;
        ctx.save();
        ctx.setLineDash([6, 4]);
        ctx.strokeStyle = EMBODIMENT_COLOR;
        for (const y of thresholds) {
          const py = u.valToPos(y, "y", true);
          if (py < u.bbox.top || py > u.bbox.top + u.bbox.height) continue;
          ctx.beginPath(); ctx.moveTo(u.bbox.left, py); ctx.lineTo(u.bbox.left + u.bbox.width, py); ctx.stroke();
        }
        ctx.restore();
        drawn.points = values.reduce((n, col) => n + col.filter((v) => v != null).length, 0);
      }],
    },
  };
  const u = new uPlot(opts, [t, ...values], el);
  const plot = finish(u, el, { onSeek });
  plot.drawn = drawn;
  return plot;
}

function opts_range(t) {
  const lo = t.length ? t[0] : 0;
  const hi = t.length ? t[t.length - 1] : 1;
  return () => [lo, hi > lo ? hi : lo + 1];
}

// rows × time: values[row][i] (null: nothing); colour by value / vmax (viridis), or one colour for states.
// `spans`: [{row, from, to}] outlined on their row (episodes).
export function rasterPlot(el, { t, rows, values, unit, label, width, vmax, state = false, spans = [], onSeek,
  rowHeight = 16 }) {
  const height = Math.max(120, rows.length * Math.max(rowHeight, rows.length <= 4 ? 24 : 0) + 60);
  const max = vmax ?? Math.max(1e-9, ...values.flat().filter((v) => v != null && Number.isFinite(v)));
  const drawn = { cells: 0, spans: 0, vmax: max };
  const step = t.length > 1 ? (t[t.length - 1] - t[0]) / (t.length - 1) : 1;
  const opts = {
    width, height, legend: { show: false },
    cursor: { sync: { key: SYNC }, drag: { x: false, y: false }, points: { show: false }, y: false },
    scales: { x: { time: false, range: opts_range(t) }, y: { range: [0, Math.max(1, rows.length)] } },
    axes: axes(label, {
      splits: () => rows.map((_, k) => k + 0.5),
      values: (u, splits) => splits.map((s) => rows[Math.floor(s)] ?? ""),
      size: 80, gap: 4, grid: { show: false },
    }),
    series: [{}, { label, stroke: "transparent", points: { show: false }, paths: () => null }],
    hooks: {
      draw: [(u) => {
        const ctx = u.ctx;
        ctx.save();
        let cells = 0;
        for (let r = 0; r < rows.length; r++) {
          const y0 = u.valToPos(r + 1, "y", true), y1 = u.valToPos(r, "y", true);
          const col = values[r];
          for (let i = 0; i < t.length; i++) {
            const v = col[i];
            if (v == null || (state && !v)) continue;
            const x0 = u.valToPos(t[i], "x", true);
            const x1 = u.valToPos(i + 1 < t.length ? t[i + 1] : t[i] + step, "x", true);
            ctx.fillStyle = state ? OKABE_ITO[r % OKABE_ITO.length] : viridis(v / max);
            ctx.fillRect(x0, y0 + 1, Math.max(1, x1 - x0), Math.max(1, y1 - y0 - 2));
            cells += 1;
          }
        }
        ctx.strokeStyle = EPISODE_COLOR;
        ctx.lineWidth = 2 * devicePixelRatio;
        for (const s of spans) {
          if (s.row < 0) continue;
          const x0 = u.valToPos(s.from, "x", true), x1 = Math.max(u.valToPos(s.to, "x", true), x0 + 3);
          const y0 = u.valToPos(s.row + 1, "y", true), y1 = u.valToPos(s.row, "y", true);
          ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
        }
        ctx.restore();
        drawn.cells = cells;
        drawn.spans = spans.filter((s) => s.row >= 0).length;
      }],
    },
  };
  const u = new uPlot(opts, [t, t.map(() => null)], el);
  const plot = finish(u, el, { onSeek });
  plot.drawn = drawn;
  plot.scaleText = state ? "" : `colour: 0 → ${max.toFixed(max < 10 ? 2 : 0)} ${unit} (viridis)`;
  return plot;
}

// A small colour bar for a raster's legend.
export function colourBar(label) {
  const canvas = document.createElement("canvas");
  canvas.width = 120; canvas.height = 10;
  canvas.className = "colour-bar";
  canvas.setAttribute("aria-hidden", "true");
  const ctx = canvas.getContext("2d");
  for (let x = 0; x < 120; x++) { ctx.fillStyle = viridis(x / 119); ctx.fillRect(x, 0, 1, 10); }
  const box = document.createElement("span");
  box.className = "scale";
  box.append(canvas, document.createTextNode(` ${label}`));
  return box;
}

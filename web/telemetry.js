// Rolling plots of the last 10 s per spool (current, tension, position error), one uPlot
// each with a line per tendon in the tendon's colour. Every state is kept; the plots are
// redrawn at most 10 times a second (fewer with the page's lower `fps`), and samples older
// than the window are dropped, so memory stays flat over a long session.

import uPlot from './vendor/uplot/uPlot.esm.js';

const WINDOW_S = 10;
const MAX_REDRAW_HZ = 10;

const QUANTITIES = [
  { key: 'current_ma', title: 'current', unit: 'mA' },
  { key: 'tension_n', title: 'tension', unit: 'N' },
  { key: 'position_error_mm', title: 'position error', unit: 'mm' },
];

export class Plots {
  /** `tendons`: hello.hand.tendons; `colors`: one CSS colour per tendon; `maxFps`: the
   * page's drawing rate cap. */
  constructor(container, tendons, colors, maxFps = MAX_REDRAW_HZ) {
    this.container = container;
    this.redrawMs = 1000 / Math.min(Math.max(maxFps, 1), MAX_REDRAW_HZ);
    container.replaceChildren();
    this.t = [];
    this.values = QUANTITIES.map(() => tendons.map(() => []));
    this.lastDraw = 0;
    this.plots = QUANTITIES.map((q) => {
      const div = document.createElement('div');
      div.className = 'plot';
      div.id = `plot-${q.key}`;
      container.append(div);
      const opts = {
        title: `${q.title} (${q.unit})`,
        width: Math.max(container.clientWidth - 4, 200),
        height: 120,
        legend: { show: false },
        cursor: { show: false },
        scales: { x: { time: false } },
        axes: [
          { size: 24, values: (u, ticks) => ticks.map((v) => `${v.toFixed(0)} s`) },
          { size: 44 },
        ],
        series: [{}, ...tendons.map((t, i) => ({ label: t.name, stroke: colors[i], width: 1.25, points: { show: false } }))],
      };
      return new uPlot(opts, [[], ...tendons.map(() => [])], div);
    });
    this.resizer = new ResizeObserver(() => {
      const w = Math.max(container.clientWidth - 4, 200);
      for (const p of this.plots) p.setSize({ width: w, height: 120 });
    });
    this.resizer.observe(container);
  }

  /** Adds one state message's samples; redraws when due. */
  push(state) {
    if (typeof state.t_s !== 'number') return;
    if (this.t.length && state.t_s < this.t[this.t.length - 1]) this.clear(); // a new run
    this.t.push(state.t_s);
    QUANTITIES.forEach((q, qi) => {
      const row = state[q.key] || [];
      this.values[qi].forEach((series, i) => series.push(row[i] ?? null));
    });
    const cutoff = state.t_s - WINDOW_S;
    let drop = 0;
    while (drop < this.t.length && this.t[drop] < cutoff) drop++;
    if (drop > 0) {
      this.t.splice(0, drop);
      for (const q of this.values) for (const s of q) s.splice(0, drop);
    }
    const now = performance.now();
    if (now - this.lastDraw >= this.redrawMs) {
      this.lastDraw = now;
      this.plots.forEach((p, qi) => p.setData([this.t, ...this.values[qi]]));
    }
  }

  clear() {
    this.t.length = 0;
    for (const q of this.values) for (const s of q) s.length = 0;
  }

  dispose() {
    this.resizer.disconnect();
    for (const p of this.plots) p.destroy();
    this.container.replaceChildren();
  }
}

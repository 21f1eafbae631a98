// The keyboard strip under the 3D view: one SVG group per key (`#key-<label>`), looking down
// on the key tops (+x right, distal up), with the classes `target` (the key a finger is going
// to), `pressed` and `unreachable` set from the typing state and the muscle-loss answer.

const SVG_NS = 'http://www.w3.org/2000/svg';

/** Draws `keys` (hello.keyboard.keys) into `svg`; returns label -> group element. */
export function buildKeyboard(svg, keys) {
  svg.replaceChildren();
  const byLabel = new Map();
  if (!keys || keys.length === 0) {
    svg.setAttribute('hidden', '');
    return byLabel;
  }
  svg.removeAttribute('hidden');
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const k of keys) {
    const [w, h] = k.size_mm;
    const [x, y] = k.center_mm;
    x0 = Math.min(x0, x - w / 2); x1 = Math.max(x1, x + w / 2);
    // SVG y grows downwards: distal (+y) at the top.
    y0 = Math.min(y0, -y - h / 2); y1 = Math.max(y1, -y + h / 2);
  }
  const pad = 2;
  svg.setAttribute('viewBox', `${x0 - pad} ${y0 - pad} ${x1 - x0 + 2 * pad} ${y1 - y0 + 2 * pad}`);
  svg.setAttribute('preserveAspectRatio', 'xMidYMid meet');
  for (const k of keys) {
    const [w, h] = k.size_mm;
    const [x, y] = k.center_mm;
    const g = document.createElementNS(SVG_NS, 'g');
    g.setAttribute('id', `key-${k.label}`);
    g.setAttribute('class', 'key');
    g.dataset.label = k.label;
    const r = document.createElementNS(SVG_NS, 'rect');
    r.setAttribute('x', x - w / 2 + 0.6);
    r.setAttribute('y', -y - h / 2 + 0.6);
    r.setAttribute('width', Math.max(w - 1.2, 1));
    r.setAttribute('height', Math.max(h - 1.2, 1));
    r.setAttribute('rx', 2);
    const t = document.createElementNS(SVG_NS, 'text');
    t.setAttribute('x', x);
    t.setAttribute('y', -y + 2.5);
    t.setAttribute('text-anchor', 'middle');
    t.textContent = keyCaption(k.label);
    const title = document.createElementNS(SVG_NS, 'title');
    title.textContent = k.label;
    g.append(r, t, title);
    svg.append(g);
    byLabel.set(k.label, g);
  }
  return byLabel;
}

const CAPTIONS = {
  space: 'space', minus: '-', equals: '=', left_bracket: '[', right_bracket: ']',
  backslash: '\\', semicolon: ';', quote: "'", apostrophe: "'", comma: ',', period: '.',
  slash: '/', grave: '`', backtick: '`',
};

/** What a key shows on its top: its character for punctuation names, else its label. */
export function keyCaption(label) {
  return CAPTIONS[label] ?? label;
}

/** Sets the classes and tooltips of every key from `marks` (label -> {target, pressed,
 * unreachable, note}). */
export function applyKeyMarks(byLabel, marks) {
  for (const [label, g] of byLabel) {
    const m = marks.get(label);
    g.classList.toggle('target', !!m?.target);
    g.classList.toggle('pressed', !!m?.pressed);
    g.classList.toggle('unreachable', !!m?.unreachable);
    g.querySelector('title').textContent = m?.note ? `${label}: ${m.note}` : label;
  }
}

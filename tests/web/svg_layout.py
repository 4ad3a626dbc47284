"""How chromium lays out a matplotlib SVG opened alone (``page.goto(<plot>.svg)``): text boxes,
legends and axes, for the plot-layout tests of the job and compare pages.

:data:`LAYOUT_JS` (``page.evaluate(LAYOUT_JS)``) returns

- ``overlaps``: pairs of texts whose boxes overlap (by more than half a pixel each way), and
  ``['legend', text]`` for a text outside a legend under the legend's frame;
- ``legend_on_axes``: ``[legend, axes]`` where a legend's frame covers an axes' data area (its
  background patch, the first ``patch_`` of the axes group);
- ``legend_outside``: legends whose frame is not inside the figure;
- ``empty``: axes that draw no data (nothing clipped to them);
- ``axes`` and ``legends``: their counts, and ``legend_texts``: each legend's entries in order.

Texts are matplotlib's ``text_`` groups; their words are read from the comment matplotlib writes
in each (``svg.fonttype`` ``path``) or from their ``<text>`` (``svg.fonttype`` ``none``)."""

LAYOUT_JS = """() => {
  const box = e => { const r = e.getBoundingClientRect(); return {x0: r.left, y0: r.top, x1: r.right, y1: r.bottom}; };
  const hit = (a, b) => Math.min(a.x1, b.x1) - Math.max(a.x0, b.x0) > 0.5
    && Math.min(a.y1, b.y1) - Math.max(a.y0, b.y0) > 0.5;
  const words = g => (g.innerHTML.match(/<!-- (.*?) -->/) || [null, g.textContent.trim() || g.id])[1];
  const texts = [...document.querySelectorAll('g[id^="text_"]')]
    .map(g => ({g, b: box(g), w: words(g)})).filter(t => t.b.x1 - t.b.x0 > 0 && t.b.y1 - t.b.y0 > 0);
  const overlaps = [];
  for (let i = 0; i < texts.length; i++)
    for (let j = i + 1; j < texts.length; j++)
      if (!texts[i].g.contains(texts[j].g) && !texts[j].g.contains(texts[i].g) && hit(texts[i].b, texts[j].b))
        overlaps.push([texts[i].w, texts[j].w]);
  const axes = [...document.querySelectorAll('g[id^="axes_"]')];
  const legends = [...document.querySelectorAll('g[id^="legend_"]')];
  const figure = box(document.querySelector('svg'));
  const legendOnAxes = [], legendOutside = [], legendTexts = [];
  for (const lg of legends) {
    const frame = box(lg.querySelector('g[id^="patch_"]') || lg);
    for (const t of texts) if (!lg.contains(t.g) && hit(frame, t.b)) overlaps.push(['legend', t.w]);
    for (const a of axes) {
      const area = a.querySelector(':scope > g[id^="patch_"]');
      if (area && hit(frame, box(area))) legendOnAxes.push([lg.id, a.id]);
    }
    if (frame.x0 < figure.x0 - 0.5 || frame.y0 < figure.y0 - 0.5 || frame.x1 > figure.x1 + 0.5
        || frame.y1 > figure.y1 + 0.5) legendOutside.push(lg.id);
    legendTexts.push(texts.filter(t => lg.contains(t.g)).map(t => t.w));
  }
  const empty = axes.filter(a => !a.querySelector('[clip-path]')).map(a => a.id);
  return {overlaps, legend_on_axes: legendOnAxes, legend_outside: legendOutside, empty,
          axes: axes.length, legends: legends.length, legend_texts: legendTexts};
}"""

"""The dashboard's two pages: plain HTML and a short script that polls the JSON API every
second and draws each case's convergence (design values and objective per evaluation) as
SVG. Self-contained: no script or style is fetched from elsewhere."""

_STYLE = """<style>
body { font: 14px system-ui, sans-serif; margin: 1.5em; color: #222 }
table { border-collapse: collapse; margin: .5em 0 1em } td, th { padding: 2px 10px;
border-bottom: 1px solid #ddd; text-align: left } .done { color: #1a7f37 }
.running { color: #9a6700 } .failed { color: #cf222e } .pending { color: #777 }
.case { display: inline-block; margin: 0 1em 1em 0; vertical-align: top }
svg { border: 1px solid #ccc; background: #fff }
</style>"""

INDEX = """<!doctype html><html><head><meta charset="utf-8"><title>fourdp studies</title>
""" + _STYLE + """</head><body><h1>fourdp studies</h1>
<table id="studies"><thead><tr><th>study</th><th>cases</th><th>done</th><th>running</th>
<th>failed</th><th>pending</th><th>iterations</th><th>state</th></tr></thead><tbody></tbody>
</table><p>JSON: <a href="/api/studies">/api/studies</a></p>
<script>
async function refresh() {
  const r = await fetch('/api/studies'); const d = await r.json();
  document.querySelector('#studies tbody').innerHTML = d.studies.map(s =>
    `<tr><td><a href="/study/${s.name}">${s.name}</a></td><td>${s.cases_total}</td>` +
    ['done', 'running', 'failed', 'pending'].map(k => `<td>${s.counts[k]}</td>`).join('') +
    `<td>${s.iterations}</td><td>${s.complete ? 'complete' : (s.live ? 'running' :
    'stopped')}</td></tr>`).join('');
}
refresh(); setInterval(refresh, 1000);
</script></body></html>"""

STUDY = """<!doctype html><html><head><meta charset="utf-8"><title>{{NAME}}</title>
""" + _STYLE + """</head><body><p><a href="/">all studies</a></p><h1>{{NAME}}</h1>
<p id="state"></p><table id="cases"><thead><tr><th>case</th><th>status</th>
<th>iterations</th><th>simulation time (s)</th><th>optimum</th><th>reason</th></tr></thead>
<tbody></tbody></table><h2>Convergence</h2><div id="plots"></div>
<h2>Results</h2><div id="results">(when the study is complete)</div>
<p id="files"></p><p>JSON: <a href="/api/studies/{{NAME}}">/api/studies/{{NAME}}</a></p>
<script>
const NAME = "{{NAME}}";
const fmt = v => v === null || v === undefined ? '' :
  (typeof v === 'number' && !Number.isInteger(v) ? +v.toPrecision(6) : v);
function plot(series, key, label) {           // one SVG line plot of series[i][key]
  const w = 260, h = 140, m = 40;
  const ys = series.map(p => key === 'objective' ? Math.log10(Math.max(p.objective, 1e-30))
                                                 : p.x[0]);
  if (!ys.length) return `<svg width="${w}" height="${h}"></svg>`;
  const lo = Math.min(...ys), hi = Math.max(...ys), n = Math.max(ys.length - 1, 1);
  const X = i => m + (w - 2 * m) * i / n;
  const Y = v => h - m - (h - 2 * m) * (hi > lo ? (v - lo) / (hi - lo) : 0.5);
  const pts = ys.map((v, i) => `${X(i).toFixed(1)},${Y(v).toFixed(1)}`).join(' ');
  return `<svg width="${w}" height="${h}" data-points="${ys.length}">` +
    `<polyline fill="none" stroke="#0969da" stroke-width="1.5" points="${pts}"/>` +
    ys.map((v, i) => `<circle cx="${X(i)}" cy="${Y(v)}" r="2.5" fill="#0969da"/>`).join('') +
    `<text x="${m}" y="14" font-size="11">${label}</text>` +
    `<text x="${m - 3}" y="${Y(hi) + 4}" font-size="9" text-anchor="end">${+hi.toPrecision(4)}</text>` +
    `<text x="${m - 3}" y="${Y(lo) + 4}" font-size="9" text-anchor="end">${+lo.toPrecision(4)}</text>` +
    `<text x="${w - m}" y="${h - 8}" font-size="10" text-anchor="end">evaluation</text></svg>`;
}
async function refresh() {
  const r = await fetch('/api/studies/' + NAME); const d = await r.json();
  if (d.error) { document.getElementById('state').textContent = d.error; return; }
  document.getElementById('state').textContent = (d.complete ? 'complete' :
    (d.live ? 'running' : 'stopped')) + ` — ${d.counts.done} done, ${d.counts.running} ` +
    `running, ${d.counts.failed} failed, ${d.counts.pending} pending; ${d.iterations} ` +
    `evaluations, ${d.simulation_time_s} s of simulation`;
  document.querySelector('#cases tbody').innerHTML = d.cases.map(c =>
    `<tr id="case-${c.key}"><td>${c.label}</td><td class="${c.status}">${c.status}</td>` +
    `<td>${c.iterations}</td><td>${c.simulation_time_s}</td>` +
    `<td>${c.optimum ? c.optimum.map(v => v.toPrecision(6)).join(', ') : ''}</td>` +
    `<td>${c.failure ? c.failure + ': ' + c.reason : ''}</td></tr>`).join('');
  document.getElementById('plots').innerHTML = d.cases.map(c =>
    `<div class="case" id="plot-${c.key}"><b>${c.label}</b><br>` +
    plot(c.series, 'x', 'design variable') + plot(c.series, 'objective', 'log10 J') +
    '</div>').join('');
  if (d.table) document.getElementById('results').innerHTML = '<b>' + d.table.title +
    '</b><table><tr>' + d.table.columns.map(h => `<th>${h}</th>`).join('') + '<th>note</th></tr>' +
    d.table.rows.map(row => '<tr>' + d.table.columns.map(h => `<td>${fmt(row[h])}</td>`)
      .join('') + `<td>${row.note}</td></tr>`).join('') + '</table>';
  document.getElementById('files').textContent = d.exported.length ?
    'exported for ParaView: ' + d.exported.join(', ') : '';
}
refresh(); setInterval(refresh, 1000);
</script></body></html>"""

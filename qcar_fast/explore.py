"""The interactive explorer: one HTML page over a grid file or dataset folder.

``write_explorer`` reads the file's metric columns once, in batches (memory bounded by the
kept cells plus one batch, whatever the grid's size), keeps a subsample of every swept axis
(``kept_levels``: at most ``max_points`` levels, evenly spaced in index, both ends and the
middle level kept, where the sliders start, as ``plot surface`` holds them; fewer when the
whole page would exceed ``SIZE_BUDGET``), and writes a page holding plotly.js (or, with
``plotly="cdn"``, a link to it), the kept values as base64 float32 arrays and a small script:
the user picks a metric and the two parameters on the axes, moves one slider per other swept
parameter (at its kept grid levels), and sees the heat map with contours, the side where the
wheel lifts off shaded behind its boundary, hovering for values with units.  The plot fills
the window's width and the height left below the controls; its axes span exactly the swept
range (log axes for log-spaced levels).  The self-contained page (the default) needs no
server and no network; the CDN one needs the network when it is opened.

It is not a plotting library (static figures are ``plots``), it never integrates, and it holds
only the kept levels: hovering shows the file's values there; between them the map's colour
is interpolated for drawing only, and the page says which levels were kept.
"""

from __future__ import annotations

import base64
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qcar_fast import analysis, escape, store
from qcar_fast._version import __version__
from qcar_fast.metrics import FREQUENCY_METRICS, METRICS
from qcar_fast.model import PARAMETERS, ParameterError

SIZE_BUDGET = 10_000_000  # [bytes] the whole page, plotly.js included, for any grid
DEFAULT_MAX_POINTS = 25  # levels kept per swept axis by default
PAGE_RESERVE = 300_000  # [bytes] of the budget kept for the page's text, levels, script and JSON keys
BASE64_BYTES_PER_VALUE = 16 / 3  # a float32 value is 4 bytes, 16/3 characters once base64-encoded
RATIO_BOUNDARY = "tire_load_ratio_peak"  # its level 1 is the lift-off boundary (tire force F = 0)
FLAG_BOUNDARY = "lifts_off"  # the boundary drawn from this flag where the ratio is absent or clamps at 1
DEFAULT_AXES = ("k1", "b1")  # the axes shown first when both are swept (as `plot surface`)
DEFAULT_METRIC = "body_acc_rms"  # the metric shown first when the file has it
EXPLORE_BATCH_ROWS = 1 << 16  # rows read per batch
PLOTLY_MODES = ("inline", "cdn")  # plotly.js embedded in the page (self-contained), or loaded from its CDN
PLOTLY_CDN = "https://cdn.plot.ly/plotly-{version}.min.js"  # plotly's own CDN, the version plotly.py bundles


@dataclass(frozen=True)
class Sample:
    """What the page holds: the kept levels of each swept axis and the metrics there."""

    source: str  # the file or folder it came from, as given
    rows: int  # rows of the file
    swept: tuple[str, ...]  # swept parameters, in grid order
    levels: dict[str, np.ndarray]  # all levels of each swept parameter
    kept: dict[str, np.ndarray]  # indices into ``levels`` of the kept levels, increasing
    fixed: dict[str, float]  # parameters held at one value
    metrics: dict[str, np.ndarray]  # float32, shape tuple(len(kept[p]) for p in swept)
    boundary: tuple[str, str | None, float] | None  # (kind "ratio" or "flag", metric name or None, level)
    flag: np.ndarray | None  # uint8 lifts_off at the kept cells, when the boundary is drawn from it


@dataclass(frozen=True)
class ExploreSummary:
    """What ``write_explorer`` wrote."""

    path: Path
    page_bytes: int  # size of the page [bytes]
    data_bytes: int  # of which the embedded values (base64) [bytes]
    kept: dict[str, tuple[int, int]]  # swept parameter -> (levels kept, levels in the file)


def kept_levels(n: int, max_points: int) -> np.ndarray:
    """Indices of the levels kept of an axis of ``n`` levels: all of them if ``n <= max_points``,
    else ``max_points`` indices evenly spaced from 0 to n - 1 (rounded to the nearest, both ends
    kept; every k-th level when (n - 1) is a multiple of (max_points - 1)), and from 3 points on
    the middle level (index (n - 1) // 2, ``analysis.middle_level``) too, each half spaced evenly
    on its own: the slider starts at the level ``plot surface`` holds.

    Parameters
    ----------
    n : int
        Levels of the axis.
    max_points : int
        Most levels to keep, at least 2.
    """
    if max_points < 2:
        raise ParameterError(f"--max-points {max_points}: keep at least 2 levels per axis")
    if n <= max_points:
        return np.arange(n, dtype=np.int64)
    if max_points < 3:
        return np.floor(np.linspace(0.0, n - 1.0, max_points) + 0.5).astype(np.int64)
    mid = (n - 1) // 2
    left = min(max(round(mid / (n - 1) * (max_points - 1)) + 1, 2), max_points - 1)  # points in 0..mid
    halves = np.concatenate([np.linspace(0.0, mid, left), np.linspace(mid, n - 1.0, max_points - left + 1)[1:]])
    return np.unique(np.floor(halves + 0.5).astype(np.int64))


def initial_index(levels: np.ndarray, kept: np.ndarray) -> int:
    """Where a slider starts: the position among the ``kept`` level indices of the axis's middle
    level (``analysis.middle_level`` of ``levels``), or of the kept level nearest to it."""
    values = np.asarray(levels, dtype=np.float64)
    middle = analysis.middle_level(values)
    return int(np.argmin(np.abs(values[np.asarray(kept)] - middle)))


def value_cap(plotly_bytes: int) -> int:
    """Most float32 values the page may embed so that it stays within ``SIZE_BUDGET``, for a
    plotly.js of ``plotly_bytes`` bytes."""
    return max(0, int((SIZE_BUDGET - plotly_bytes - PAGE_RESERVE) / BASE64_BYTES_PER_VALUE))


def fit_counts(totals: Sequence[int], max_points: int, per_cell: int, cap: int) -> list[int]:
    """Levels to keep per axis: at most ``max_points`` each, then the largest count lowered by
    one at a time until ``per_cell`` values per kept cell fit in ``cap`` values.

    Parameters
    ----------
    totals : sequence of int
        Levels of each swept axis in the file.
    per_cell : int
        Values embedded per grid cell (one per metric, one more for a lift-off flag).
    cap : int
        Most values the page may hold (``value_cap``).
    """
    counts = [min(n, max_points) for n in totals]
    while math.prod(counts) * per_cell > cap:
        i = max(range(len(counts)), key=lambda j: counts[j])
        if counts[i] <= 2:
            raise ParameterError(
                f"{len(counts)} swept parameters with {per_cell} values per combination do not fit in the "
                f"page's {SIZE_BUDGET / 1e6:g} MB even at 2 levels each"
            )
        counts[i] -= 1
    return counts


def _boundary(path: Path, names: Sequence[str], metrics: Sequence[str]) -> tuple[str, str | None, float] | None:
    """How the lift-off boundary is drawn: the ratio's level 1 where the tire force is the
    linear (glued) one, the lifts_off flag's 0.5 where the ratio is absent or the contact tire
    clamps it at 1, nothing when the file has neither."""
    laws = store.read_run(path).get("laws", {})
    contact = isinstance(laws, dict) and laws.get("tire") == "contact"
    if RATIO_BOUNDARY in metrics and not (contact and FLAG_BOUNDARY in names):
        return ("ratio", RATIO_BOUNDARY, 1.0)
    if FLAG_BOUNDARY in names:
        return ("flag", None, 0.5)
    return None


def sample(path: str | os.PathLike[str], max_points: int = DEFAULT_MAX_POINTS, plotly_bytes: int = 0) -> Sample:
    """Read the kept cells of every metric of a grid file or dataset folder in one pass.

    Parameters
    ----------
    path : str or path
        A grid file written by ``qcar-fast grid`` or a dataset folder.
    max_points : int
        Most levels kept per swept axis (``kept_levels``).
    plotly_bytes : int
        Size of the plotly.js to embed [bytes], for the size budget (``value_cap``).
    """
    path = Path(path)
    grid = analysis.load_grid(path)  # checks the rows are the grid the metadata describes
    if len(grid.swept) < 2:
        raise ParameterError(f"{path}: explore needs two swept parameters; this file sweeps only {grid.swept[0]}")
    metrics = list(grid.metrics)
    if not metrics:
        raise ParameterError(f"{path}: no metric columns to explore")
    names = store.read_schema(path).names
    boundary = _boundary(path, names, metrics)
    use_flag = boundary is not None and boundary[0] == "flag"
    totals = [len(grid.levels[p]) for p in grid.swept]
    counts = fit_counts(totals, max_points, len(metrics) + int(use_flag), value_cap(plotly_bytes))
    kept = {p: kept_levels(n, c) for p, n, c in zip(grid.swept, totals, counts, strict=True)}
    shape = tuple(len(kept[p]) for p in grid.swept)
    strides = [math.prod(totals[i + 1 :]) for i in range(len(totals))]
    out_strides = [math.prod(shape[i + 1 :]) for i in range(len(shape))]
    position = []  # per axis: level index -> position among the kept levels, -1 if dropped
    for p, n in zip(grid.swept, totals, strict=True):
        pos = np.full(n, -1, dtype=np.int64)
        pos[kept[p]] = np.arange(len(kept[p]))
        position.append(pos)
    cells = math.prod(shape)
    values = {m: np.full(cells, np.nan, dtype=np.float32) for m in metrics}
    flag = np.zeros(cells, dtype=np.uint8) if use_flag else None
    columns = metrics + ([FLAG_BOUNDARY] if use_flag else [])
    start = 0
    for batch in store.iter_batches(path, columns, EXPLORE_BATCH_ROWS):
        row = np.arange(start, start + batch.num_rows, dtype=np.int64)
        start += batch.num_rows
        target = np.zeros(batch.num_rows, dtype=np.int64)
        keep = np.ones(batch.num_rows, dtype=bool)
        for pos, n, stride, out_stride in zip(position, totals, strides, out_strides, strict=True):
            at = pos[(row // stride) % n]
            keep &= at >= 0
            target += at * out_stride
        if not keep.any():
            continue
        where = target[keep]
        for m in metrics:
            values[m][where] = batch.column(m).to_numpy(zero_copy_only=False)[keep]
        if flag is not None:
            flag[where] = batch.column(FLAG_BOUNDARY).to_numpy(zero_copy_only=False)[keep]
    return Sample(
        source=str(path),
        rows=start,
        swept=grid.swept,
        levels=dict(grid.levels),
        kept=kept,
        fixed=dict(grid.fixed),
        metrics={m: v.reshape(shape) for m, v in values.items()},
        boundary=boundary,
        flag=None if flag is None else flag.reshape(shape),
    )


def _b64(values: np.ndarray) -> str:
    """Base64 of the values as little-endian float32, in C order."""
    return base64.b64encode(np.ascontiguousarray(values, dtype="<f4").tobytes()).decode()


def _description(name: str) -> str:
    spec = PARAMETERS.get(name) or METRICS.get(name) or FREQUENCY_METRICS.get(name)
    return spec.description if spec is not None else ""


def page_data(s: Sample) -> dict[str, Any]:
    """The JSON the page's script reads: axes with their kept levels, metrics as base64
    little-endian float32 in C order over the swept axes, the boundary, the defaults."""
    swept = [
        {
            "name": p,
            "unit": analysis.unit(p),
            "description": _description(p),
            "levels": [float(v) for v in s.levels[p][s.kept[p]]],
            "total": len(s.levels[p]),
            "first": float(s.levels[p][0]),
            "last": float(s.levels[p][-1]),
            "log": analysis.log_spaced(s.levels[p]),  # drawn on a log axis
        }
        for p in s.swept
    ]
    metrics = []
    for m, v in s.metrics.items():
        finite = v[np.isfinite(v)]
        metrics.append(
            {
                "name": m,
                "unit": analysis.unit(m),
                "description": _description(m),
                "min": float(finite.min()) if finite.size else None,
                "max": float(finite.max()) if finite.size else None,
                "data": _b64(v),
            }
        )
    x, y = DEFAULT_AXES if all(a in s.swept for a in DEFAULT_AXES) else s.swept[:2]
    z = DEFAULT_METRIC if DEFAULT_METRIC in s.metrics else next(iter(s.metrics))
    boundary = None
    if s.boundary is not None:
        kind, metric, level = s.boundary
        boundary = {"kind": kind, "metric": metric, "level": level}
        if s.flag is not None:
            boundary["data"] = base64.b64encode(np.ascontiguousarray(s.flag, dtype=np.uint8)).decode()
    return {
        "source": s.source,
        "rows": s.rows,
        "version": __version__,
        "swept": swept,
        "fixed": [{"name": k, "unit": analysis.unit(k), "value": v} for k, v in s.fixed.items()],
        "metrics": metrics,
        "boundary": boundary,
        "initial": {"x": x, "y": y, "metric": z, "at": {p: initial_index(s.levels[p], s.kept[p]) for p in s.swept}},
    }


def _unit_suffix(unit: str) -> str:
    return "" if unit == "1" else f" {unit}"


def _script_text(text: str) -> str:
    """Text safe inside a <script> element: no '</' closes it early."""
    return text.replace("</", "<\\/")


def _kept_summary(d: dict[str, Any]) -> str:
    """How many levels of each swept axis the page holds, e.g. 'k1: 25 of 100'."""
    parts = [f"{a['name']}: {len(a['levels'])} of {a['total']}" for a in d["swept"]]
    subsampled = any(len(a["levels"]) < a["total"] for a in d["swept"])
    return ", ".join(parts) + (" (evenly spaced in index, both ends and the middle kept)" if subsampled else " (all)")


def _kept_text(d: dict[str, Any]) -> str:
    """One line per swept axis saying exactly which levels the page holds."""
    items = []
    for a in d["swept"]:
        n, total = len(a["levels"]), a["total"]
        how = "all levels" if n == total else f"{n} of {total} levels, evenly spaced in index, ends and middle kept"
        listed = ", ".join(f"{v:g}" for v in a["levels"])
        items.append(
            f"<li><b>{escape.html(a['name'])}</b>: {how} ({a['first']:g} .. {a['last']:g} "
            f"{escape.html(a['unit'])}): {listed}</li>"
        )
    return "\n".join(items)


def render_page(s: Sample, plotly_js: str, plotly_src: str | None = None) -> str:
    """The explorer page: plotly.js, the data and the script, in one HTML document; with
    ``plotly_src`` (a URL) the page loads plotly.js from there instead of holding ``plotly_js``."""
    d = page_data(s)
    data_bytes = sum(len(m["data"]) for m in d["metrics"]) + len((d["boundary"] or {}).get("data", ""))
    fixed = ", ".join(f"{f['name']} = {f['value']:g}{_unit_suffix(f['unit'])}" for f in d["fixed"]) or "none"
    cells = math.prod(len(a["levels"]) for a in d["swept"])
    title = f"qcar-fast explorer: {s.source}"
    if plotly_src is None:
        plotly_text = f"plotly.js {len(plotly_js) / 1e6:.2f} MB"
        plotly_tag = f"<script>{_script_text(plotly_js)}</script>"
    else:
        plotly_text = f"plotly.js from {escape.html(plotly_src)}, loaded over the network"
        plotly_tag = f"<script src='{escape.html(plotly_src)}' charset='utf-8'></script>"
    info = (
        f"<p>{s.rows:,} rows of <code>{escape.html(s.source)}</code>; this page holds {cells:,} of them "
        f"({len(d['metrics'])} metrics as float32, {data_bytes / 1e6:.2f} MB; {plotly_text}; "
        f"page budget {SIZE_BUDGET / 1e6:g} MB). Fixed: {escape.html(fixed)}.</p>"
        f"<p id='kept'>Levels kept: {escape.html(_kept_summary(d))}.</p>"
        f"<details><summary>The kept levels of each swept parameter</summary><ul>{_kept_text(d)}</ul>"
        "<p>Values are the file's own at the kept levels (no interpolation, no averaging), rounded to float32 "
        "(7 significant digits); between the levels the map's colour is interpolated for drawing only.</p></details>"
    )
    return (
        "<!DOCTYPE html>\n<html lang='en'>\n<head>\n<meta charset='utf-8'>\n"
        f"<title>{escape.html(title)}</title>\n<style>{_CSS}</style>\n"
        f"{plotly_tag}\n</head>\n<body>\n"
        f"<h1>{escape.html(title)}</h1>\n{info}\n"
        "<div id='controls'>"
        "<label>metric <select id='metric'></select></label> "
        "<label>x <select id='xaxis'></select></label> "
        "<label>y <select id='yaxis'></select></label>"
        "<div id='sliders'></div></div>\n"
        "<p id='status'></p>\n<div id='plot'></div>\n"
        f"<script type='application/json' id='qcar-data'>{escape.script_json(d)}</script>\n"
        f"<script>{_JS}</script>\n</body>\n</html>\n"
    )


def write_explorer(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    max_points: int = DEFAULT_MAX_POINTS,
    force: bool = False,
    plotly: str = "inline",
) -> ExploreSummary:
    """Write the explorer page of the grid file or dataset folder ``path`` to ``out`` (.html).

    Parameters
    ----------
    max_points : int
        Most levels kept per swept axis (fewer if the page would exceed ``SIZE_BUDGET``).
    force : bool
        Replace ``out`` if it exists.
    plotly : {"inline", "cdn"}
        Embed plotly.js (about 4.7 MB: the page is self-contained, the default) or link to it on
        plotly's CDN (``PLOTLY_CDN``: a page of a small grid is then a few kB, and needs the
        network when opened).
    """
    if plotly not in PLOTLY_MODES:
        raise ParameterError(f"--plotly {plotly!r}: one of {', '.join(PLOTLY_MODES)}")
    out = Path(out)
    store.check_suffix(out, (".html",), "explorer pages")
    store.check_writable(out, force)
    from plotly.offline import get_plotlyjs, get_plotlyjs_version  # only this command pays for plotly

    if plotly == "inline":
        plotly_js, src = get_plotlyjs(), None
    else:
        plotly_js, src = "", PLOTLY_CDN.format(version=get_plotlyjs_version())
    s = sample(path, max_points, len(plotly_js.encode()))
    text = render_page(s, plotly_js, src)
    data = text.encode()
    with store.atomic_path(out, force) as tmp:
        tmp.write_bytes(data)
    return ExploreSummary(
        path=out,
        page_bytes=len(data),
        data_bytes=sum(4 * math.ceil(4 * v.size / 3) for v in s.metrics.values()),
        kept={p: (len(s.kept[p]), len(s.levels[p])) for p in s.swept},
    )


_CSS = """
body { font-family: sans-serif; margin: 0.6em 1em; color: #222; }
h1 { font-size: 1.1em; margin: 0.2em 0; overflow-wrap: anywhere; }
p { margin: 0.3em 0; overflow-wrap: anywhere; }
#controls label { margin-right: 1.5em; white-space: nowrap; }
#controls select { max-width: 18em; }
#sliders { margin-top: 0.4em; }
.slider { display: inline-block; margin: 0.2em 2em 0.2em 0; }
.slider.onaxis { opacity: 0.4; }
.slider input { vertical-align: middle; width: 12em; max-width: 40vw; }
#plot { width: 100%; height: 480px; }
#status { min-height: 1.2em; }
details { font-size: 0.9em; }
"""

# The page's script: decode the data, fill the controls, draw with Plotly.react on every change.
_JS = r"""
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("qcar-data").textContent);
  const axes = D.swept, names = axes.map(a => a.name);
  const shape = axes.map(a => a.levels.length);
  const strides = shape.map((_, i) => shape.slice(i + 1).reduce((p, n) => p * n, 1));
  const metrics = {};
  D.metrics.forEach(m => { metrics[m.name] = m; });
  const cache = {};

  function bytes(b64) {
    const s = atob(b64), u = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return u;
  }
  function float32(b64) {  // little-endian float32, whatever the machine's byte order
    const u = bytes(b64), view = new DataView(u.buffer), out = new Float32Array(u.length / 4);
    for (let i = 0; i < out.length; i++) out[i] = view.getFloat32(4 * i, true);
    return out;
  }
  function values(name) {
    if (!(name in cache)) cache[name] = float32(metrics[name].data);
    return cache[name];
  }
  const flag = D.boundary && D.boundary.kind === "flag" ? bytes(D.boundary.data) : null;

  const state = {
    metric: D.initial.metric, x: D.initial.x, y: D.initial.y,
    at: Object.fromEntries(axes.map(a => [a.name, D.initial.at[a.name]])),  // middle levels (page_data)
  };

  function fmt(v) { return String(Number(Number(v).toPrecision(5))); }
  // contour levels over the metric's whole range (the same in every slice): about 8, at a round step
  function levels(m) {
    if (m.min === null || !(m.max > m.min)) return null;
    const raw = (m.max - m.min) / 8, p = Math.pow(10, Math.floor(Math.log10(raw)));
    const size = [1, 2, 2.5, 5, 10].map(f => f * p).find(s => s >= raw);
    return { start: Math.ceil(m.min / size) * size, end: Math.floor(m.max / size) * size, size: size };
  }
  function unitText(u) { return u === "1" ? "" : " " + u; }
  function unitLabel(u) { return u === "1" || !u ? "-" : u; }  // between brackets, as store.unit_label

  // z[r][c] over y (rows) and x (columns), the other axes at their slider levels
  function slice(arr) {
    const ix = names.indexOf(state.x), iy = names.indexOf(state.y);
    let base = 0;
    names.forEach((n, i) => { if (i !== ix && i !== iy) base += state.at[n] * strides[i]; });
    const z = [];
    for (let r = 0; r < shape[iy]; r++) {
      const row = [];
      for (let c = 0; c < shape[ix]; c++) {
        const v = arr[base + r * strides[iy] + c * strides[ix]];
        row.push(Number.isFinite(v) ? v : null);
      }
      z.push(row);
    }
    return z;
  }

  function fillSelect(id, options, value) {
    const el = document.getElementById(id);
    el.innerHTML = "";
    options.forEach(o => {
      const opt = document.createElement("option");
      opt.value = o.name;
      opt.textContent = o.name + " [" + unitLabel(o.unit) + "]";
      opt.title = o.description || "";
      el.appendChild(opt);
    });
    el.value = value;
    return el;
  }

  const sliders = document.getElementById("sliders");
  axes.forEach(a => {
    const box = document.createElement("div");
    box.className = "slider";
    box.id = "box-" + a.name;
    const label = document.createElement("label");
    label.textContent = a.name + " ";
    const input = document.createElement("input");
    input.type = "range"; input.min = 0; input.max = a.levels.length - 1; input.step = 1;
    input.value = state.at[a.name]; input.id = "slider-" + a.name; input.title = a.description;
    const shown = document.createElement("span");
    shown.id = "value-" + a.name;
    input.addEventListener("input", () => { state.at[a.name] = Number(input.value); draw(); });
    label.appendChild(input);
    box.appendChild(label);
    box.appendChild(shown);
    sliders.appendChild(box);
  });

  const metricSel = fillSelect("metric", D.metrics, state.metric);
  const xSel = fillSelect("xaxis", axes, state.x);
  const ySel = fillSelect("yaxis", axes, state.y);
  metricSel.addEventListener("change", () => { state.metric = metricSel.value; draw(); });
  function pickAxis(which, other, sel, otherSel) {
    if (sel.value === state[other]) { state[other] = state[which]; otherSel.value = state[other]; }
    state[which] = sel.value;
    draw();
  }
  xSel.addEventListener("change", () => pickAxis("x", "y", xSel, ySel));
  ySel.addEventListener("change", () => pickAxis("y", "x", ySel, xSel));

  const plot = document.getElementById("plot");
  let renders = 0;

  function draw() {
    const m = metrics[state.metric];
    const ax = axes[names.indexOf(state.x)], ay = axes[names.indexOf(state.y)];
    axes.forEach(a => {
      const onAxis = a.name === state.x || a.name === state.y;
      document.getElementById("box-" + a.name).className = "slider" + (onAxis ? " onaxis" : "");
      document.getElementById("slider-" + a.name).disabled = onAxis;
      document.getElementById("value-" + a.name).textContent = onAxis
        ? "(on an axis)" : "= " + fmt(a.levels[state.at[a.name]]) + unitText(a.unit) +
          " (level " + (state.at[a.name] + 1) + " of " + a.levels.length + " kept)";
    });
    const z = slice(values(state.metric));
    let lift = null, liftLevel = null, liftTest = "", liftName = "";
    if (D.boundary) {
      if (D.boundary.kind === "ratio") {
        lift = slice(values(D.boundary.metric)); liftLevel = D.boundary.level;
        liftTest = D.boundary.metric + " >= 1"; liftName = D.boundary.metric + " = 1";
      } else {
        lift = slice(flag); liftLevel = 0.5; liftTest = "lifts_off"; liftName = "lifts_off flag";
      }
    }
    // the ratio reaches 1 where the tire force reaches 0 (lifts off); the flag is 0 or 1
    const lifts = v => (D.boundary.kind === "ratio" ? v >= liftLevel : v > liftLevel);
    const off = lift
      ? lift.map(row => row.map(v => (v === null ? "" : lifts(v) ? "wheel lifts off" : "wheel stays on the ground")))
      : z.map(row => row.map(() => ""));
    const hover = state.x + " = %{x:.5g}" + unitText(ax.unit) + "<br>" + state.y + " = %{y:.5g}" +
      unitText(ay.unit) + "<br>" + state.metric + " = %{z:.5g}" + unitText(m.unit) + "<br>%{customdata}<extra></extra>";
    const traces = [{
      // colour interpolated between the grid's points, so that the map ends at the swept range's
      // ends (cells would reach half a step beyond them)
      type: "heatmap", x: ax.levels, y: ay.levels, z: z, customdata: off, colorscale: "Viridis",
      zsmooth: "best", zmin: m.min, zmax: m.max, hovertemplate: hover,
      colorbar: { title: { text: state.metric + " [" + unitLabel(m.unit) + "]", side: "right" } },
    }];
    const steps = levels(m);
    if (steps && shape[names.indexOf(state.x)] >= 3 && shape[names.indexOf(state.y)] >= 3) {
      traces.push({
        type: "contour", x: ax.levels, y: ay.levels, z: z, autocontour: false, showscale: false, hoverinfo: "skip",
        contours: Object.assign({ coloring: "none", showlabels: true, labelfont: { color: "white", size: 10 } }, steps),
        line: { color: "white", width: 0.8 }, name: state.metric + " contours", showlegend: false,
      });
    }
    let cellsOff = 0, cells = 0;
    if (lift) {
      off.forEach(row => row.forEach(t => { if (t) { cells++; if (t === "wheel lifts off") cellsOff++; } }));
      // the side where the wheel lifts off, its cells shaded red, and the boundary (a red line) where
      // the slice crosses it; each in the legend only when this slice draws it
      const crossing = cellsOff > 0 && cellsOff < cells;
      const shade = "rgba(232, 17, 45, 0.28)";
      traces.push({
        type: "contour", x: ax.levels, y: ay.levels, z: lift, autocontour: false, showscale: false,
        hoverinfo: "skip", contours: { start: liftLevel, end: liftLevel, size: 1, coloring: "none" },
        line: { color: "#e8112d", width: 3 }, name: "lift-off boundary (" + liftName + ")",
        showlegend: crossing, visible: crossing,
      });
      traces.push({  // filled above the boundary level only: transparent below it
        type: "contour", x: ax.levels, y: ay.levels, z: lift, autocontour: false, showscale: false,
        hoverinfo: "skip", contours: { start: liftLevel, end: liftLevel, size: 1, coloring: "fill", showlines: false },
        colorscale: [[0, "rgba(0, 0, 0, 0)"], [0.5, "rgba(0, 0, 0, 0)"], [0.5, shade], [1, shade]],
        zmin: liftLevel - 1, zmax: liftLevel + 1, zauto: false, line: { width: 0 }, name: "lift-off side",
        showlegend: false, visible: cellsOff > 0,
      });
      traces.push({  // the legend entry of the shaded cells (a heat map has none)
        type: "scatter", x: [null], y: [null], mode: "markers", hoverinfo: "skip",
        marker: { symbol: "square", size: 14, color: shade }, showlegend: cellsOff > 0, visible: cellsOff > 0,
        name: crossing ? "wheel lifts off (shaded side, " + liftTest + ")"
                       : "wheel lifts off everywhere in this slice (all shaded, " + liftTest + ")",
      });
    }
    const status = document.getElementById("status");
    status.textContent = lift
      ? "Lift-off in this slice: " + cellsOff + " of " + cells + " cells" +
        (cellsOff === 0 ? " (the wheel stays on the ground everywhere: nothing shaded)"
          : cellsOff === cells ? " (everywhere: all shaded, no boundary)"
          : " (shaded red; red line: boundary)")
      : "No lift-off boundary: the file has neither tire_load_ratio_peak nor lifts_off.";
    // the swept range exactly (log10 of it on a log axis), no padding beyond the first and last level
    const span = a => (a.log ? [Math.log10(a.first), Math.log10(a.last)] : [a.first, a.last]);
    const layout = {
      title: { text: state.metric + " over " + state.x + " and " + state.y, font: { size: 15 },
               x: 0, xref: "paper", xanchor: "left", y: 0.985, yref: "container", yanchor: "top" },
      xaxis: { title: { text: state.x + " [" + unitLabel(ax.unit) + "]" }, type: ax.log ? "log" : "linear",
               range: span(ax), autorange: false },
      yaxis: { title: { text: state.y + " [" + unitLabel(ay.unit) + "]" }, type: ay.log ? "log" : "linear",
               range: span(ay), autorange: false },
      legend: { orientation: "h", x: 0, y: 1.01, yanchor: "bottom" }, margin: { t: 70, b: 60, l: 80, r: 30 },
      uirevision: state.x + "/" + state.y,
    };
    Plotly.react(plot, traces, layout, { displaylogo: false, responsive: true }).then(() => {
      renders++;
      plot.setAttribute("data-renders", String(renders));
      fit();  // the controls' text above may have changed height
    });
  }
  // the plot fills the window's width and the height left below the controls (at least MIN_HEIGHT)
  const MIN_HEIGHT = 360;
  function fit() {
    const top = plot.getBoundingClientRect().top + window.scrollY;
    const height = Math.max(MIN_HEIGHT, Math.floor(window.innerHeight - top - 8)) + "px";
    if (plot.style.height === height) return;
    plot.style.height = height;
    if (renders > 0) Plotly.Plots.resize(plot);
  }
  window.addEventListener("resize", fit);
  window.qcarExplorer = { state: state, draw: draw, values: values, fit: fit };
  fit();
  draw();
})();
"""

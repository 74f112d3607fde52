"""``hafc report``: a results file as one self-contained interactive HTML page (Bokeh).

The page needs no network: Bokeh's JavaScript is inlined (``bokeh.resources.INLINE``) and the
data travel in the page as binary arrays (float64 kept, so a value shown equals the file's).

Sweep files (analysed or not): a map of any per-combination quantity (each metric and analysis
field, one per rate axis where it has one) over two chosen grid dimensions, the others sliced
by selectors; hover shows the combination and its value; the best cell of the slice (lowest, or
highest for a margin) under an adjustable requirement on another quantity is starred; a click
on a cell shows its combination number, every quantity there, and its time histories where the
file stores them (else the ``hafc simulate`` command that runs it). The map is recomputed in the
browser from the flat per-combination arrays by one JavaScript function (``_MAP_JS``), run when
the page is ready and on every change, so the page and its first view come from the same code.

Sweeps with scenarios (``[scenarios]``) also offer ``worst:``, ``mean:`` and ``binding:`` maps of
the main quantities over the design axes, and a strip of the chosen design point (the clicked
one; the starred best until a cell is clicked): the chosen quantity in each scenario, the
diverged or untrimmed ones marked, the binding one ringed (``_STRIP_JS``).

Tune files: the search paths over the objective map (where the file has one), the best point,
the objective and each constrained quantity per iteration with its limit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hafc_jax.io.hdf5 import (
    RATE_LABELS,
    SURFACE_LABELS,
    WEIGHT_DIRECT_LABELS,
    WEIGHT_INDIRECT_LABELS,
)
from hafc_jax.sweep.spec import DEFAULT_DELAY_MARGIN_S  # the requirement's first limit

from .table import table_of

MAX_HISTORY_SAMPLES = 200  # per combination and series
MIN_HISTORY_SAMPLES = 50  # fewer than this a history is not worth drawing
MAX_HISTORY_VALUES = 400_000  # numbers of histories a page holds (float64: 3.2 MB, 4.3 in base64)
PALETTE = "Viridis256"

# The map, recomputed from the flat arrays. Arguments: see _sweep_layout (CustomJS args).
_MAP_JS = r"""
const F = flat.data, N = F.combination.length;
const m = metric.value, xd = xdim.value, yd = ydim.value === xd ? "(none)" : ydim.value;
const fixed = {};
for (const d of dims) {
  const s = slicers[d];
  s.disabled = (d === xd || d === yd);
  fixed[d] = labels[d].indexOf(s.value);
}
const req = reqfield.value, lim = Number(reqlim.value);
let sense = bestsense.value;
if (cb_obj === metric) {
  sense = (m.includes("margin") || m.includes("stable")) ? "max" : "min";
  bestsense.value = sense;
}
const x = [], y = [], v = [], cv = [], comb = [], xl = [], yl = [];
let best = -1, bestv = NaN;
for (let c = 0; c < N; c++) {
  let keep = true;
  for (const d of dims) {
    if (d === xd || d === yd) continue;
    if (F["idx:" + d][c] !== fixed[d]) { keep = false; break; }
  }
  if (!keep) continue;
  const val = F[m][c];
  const ix = F["idx:" + xd][c], iy = yd === "(none)" ? 0 : F["idx:" + yd][c];
  x.push(ix); y.push(iy); v.push(val); comb.push(c);
  xl.push(labels[xd][ix]); yl.push(yd === "(none)" ? "" : labels[yd][iy]);
  const ok = F.done[c] === 1 && F.status[c] === 0 && Number.isFinite(val)
    && (req === "(none)" || F[req][c] >= lim);
  if (ok && (best < 0 || (sense === "min" ? val < bestv : val > bestv))) { best = c; bestv = val; }
}
// log colour where asked and where some value is > 0 (a value <= 0 is then grey, NaN)
const uselog = logcolor.active.length > 0 && v.some((a) => a > 0);
for (const a of v) cv.push(uselog ? (a > 0 ? Math.log10(a) : NaN) : a);
cells.data = {x: x, y: y, v: v, cv: cv, combination: comb, xl: xl, yl: yl};
cells.selected.indices = [];
const fin = cv.filter(Number.isFinite);
mapper.low = fin.length ? Math.min(...fin) : 0;
mapper.high = fin.length ? Math.max(...fin) : 1;
if (mapper.high === mapper.low) mapper.high = mapper.low + 1;
colorbar.title = (uselog ? "log10 " : "") + m;
const bi = comb.indexOf(best);
star.data = bi < 0 ? {x: [], y: [], combination: []}
  : {x: [x[bi]], y: [y[bi]], combination: [best]};
const nx = labels[xd].length, ny = yd === "(none)" ? 1 : labels[yd].length;
fig.x_range.start = -0.5; fig.x_range.end = nx - 0.5;
fig.y_range.start = -0.5; fig.y_range.end = ny - 0.5;
const ticks = (n, lab) => {
  const step = Math.max(1, Math.ceil(n / 8)), t = [], o = new Map();
  for (let i = 0; i < n; i += step) { t.push(i); o.set(i, lab[i]); }
  return [t, o];
};
const [tx, ox] = ticks(nx, labels[xd]);
xaxis.ticker.ticks = tx; xaxis.major_label_overrides = ox;
xaxis.axis_label = xd;
const [ty, oy] = yd === "(none)" ? [[0], new Map([[0, ""]])] : ticks(ny, labels[yd]);
yaxis.ticker.ticks = ty; yaxis.major_label_overrides = oy;
yaxis.axis_label = yd === "(none)" ? "" : yd;
fig.title.text = m + " over " + xd + (yd === "(none)" ? "" : " x " + yd)
  + (best < 0 ? "  (no cell meets the requirement)"
     : "  (star: best, combination " + best + ", " + sense + " " + bestv.toPrecision(4) + ")");
"""

# A clicked cell: its combination, every quantity there, its histories or the command.
_CELL_JS = r"""
const i = cells.selected.indices;
if (!i.length) return;
const c = cells.data.combination[i[0]];
const F = flat.data;
let rows = "";
for (const k of names) {
  const val = F[k][c];
  const shown = Number.isInteger(val) ? String(val)
    : (Number.isFinite(val) ? Number(val).toPrecision(6) : String(val));
  rows += `<tr><td>${k}</td><td class="v" data-name="${k}" data-v="${String(val)}">`
    + `${shown}</td></tr>`;
}
let cmd = command_head;
for (const a of axes) cmd += ` --set ${a}=${String(F["param:" + a][c])}`;
info.text = `<div class="cell" data-combination="${c}"><b>combination ${c}</b>`
  + ` (done ${F.done[c]}, status ${F.status[c]})<br><code>${cmd}</code>`
  + `<table>${rows}</table></div>`;
if (T > 0) {
  const H = hist.data, out = {t: times};
  for (const k of series) out[k] = H[k].slice(c * T, (c + 1) * T);
  hsel.data = out;
  for (const f of hfigs) f.title.text = f.title.text.split(":")[0] + ": combination " + c;
}
"""

# A scenario file's strip: the chosen quantity in each scenario of the chosen design point.
_STRIP_JS = r"""
const S = nscen, F = flat.data;
let c = -1;
const i = cells.selected.indices;
if (i.length) { c = cells.data.combination[i[0]]; strip.tags = [c]; }
else if (strip.tags.length) { c = strip.tags[0]; }
else if (star.data.combination.length) { c = star.data.combination[0]; }
if (c < 0) return;
const d = Math.floor(c / S);
const base = metric.value.replace(/^(worst|mean|binding):/, "");
const x = [], v = [], st = [], col = [], lab = [], comb = [];
for (let s = 0; s < S; s++) {
  const k = d * S + s;
  x.push(s); v.push(F[base][k]); st.push(F.status[k]); comb.push(k); lab.push(slabels[s]);
  col.push(F.status[k] === 0 ? "#1f77b4" : (F.status[k] === 3 ? "#999999" : "#d62728"));
}
strip.data = {x: x, v: v, status: st, color: col, scenario: lab, combination: comb};
const bk = "binding:" + base, b = (bk in F) ? F[bk][c] : -1;
ring.data = b >= 0 ? {x: [b], v: [v[b]]} : {x: [], v: []};
sfig.title.text = base + " per scenario at design point " + d + " (combinations "
  + (d * S) + "-" + (d * S + S - 1) + ")" + (b >= 0 ? "; ringed: binding, scenario " + b : "");
"""


def _labels(values) -> list[str]:
    out = []
    for v in np.asarray(values).tolist():
        out.append(f"{v:.4g}" if isinstance(v, float) else str(v))
    return out


def _grid_labels(ds, grid_dims: list[str]) -> tuple[dict[str, list[str]], list[str]]:
    """Each grid dimension's tick labels (a zip group's as ``a=.., b=..``) and the run
    parameters behind the dimensions (the axes, zip members included)."""
    labels, axes = {}, []
    for d in grid_dims:
        members = [a for a in ds.coords if ds[a].dims == (d,) and a != d]
        if members:  # a zip group, or the scenarios (scenario_set.py)
            vals = [_labels(ds[a].values) for a in members]
            labels[d] = [
                ", ".join(f"{a}={v[i]}" for a, v in zip(members, vals, strict=True))
                for i in range(ds.sizes[d])
            ]
            axes += members
        else:
            labels[d] = _labels(ds[d].values)
            axes.append(d)
    return labels, axes


def _flat_arrays(ds, grid_dims: list[str], axes: list[str]) -> tuple[dict, list[str]]:
    """The page's data: one array per combination for the numbering, done, status, grid
    positions (``idx:<dim>``), run parameters (``param:<axis>``) and every quantity (the CSV
    table's columns, ``table.table_of``)."""
    cols = table_of(ds)
    n = len(cols["combination"])
    names = [k for k in cols if k not in ("combination", "done", *axes)]
    flat = {"combination": cols["combination"], "done": cols["done"].astype(np.int32)}
    status = cols.get("status", np.zeros(n))
    flat["status"] = np.nan_to_num(status, nan=-1).astype(np.int32)
    sizes = [ds.sizes[d] for d in grid_dims]
    for d, i in zip(grid_dims, np.unravel_index(np.arange(n), sizes), strict=True):
        flat[f"idx:{d}"] = i.astype(np.int32)
    for a in axes:
        flat[f"param:{a}"] = np.asarray(cols[a], np.float64)
    flat.update({k: cols[k] for k in names})
    return flat, names


# the quantities a scenario file's page also reduces over its scenarios (sweep/robust.py)
ROBUST_QUANTITIES = ("ise:q", "ise:p", "ise:r", "hf_fraction", "plant_delay_margin_s:q")
ROBUST_SHOWN = ("worst", "mean", "binding")


def _robust_columns(path: Path, flat: dict, names: list[str]) -> list[str]:
    """For a sweep with scenarios: ``worst:``, ``mean:`` and ``binding:`` columns of the main
    quantities (each combination given its design point's value: the map over the design axes
    is the robust map, whichever scenario is sliced), added to ``flat``; their names. Scenarios
    that no design point survives are left out (as in the figures and ``hafc inspect``)."""
    from ..io import Results
    from ..sweep import robust

    with Results(path) as res:
        layout = robust.file_layout(res)
    if layout is None:
        return []
    added = []
    lost = robust.lost(layout, flat["status"])  # no design point survives them: left out
    for q in (q for q in ROBUST_QUANTITIES if q in names):
        red = robust.reduce(layout, flat[q], flat["status"], q.partition(":")[0], skip=lost)
        for how in ROBUST_SHOWN:
            flat[f"{how}:{q}"] = robust.broadcast(layout, red[how]).astype(np.float64)
            added.append(f"{how}:{q}")
    return added


def _controls(names: list[str], grid_dims: list[str], labels: dict[str, list[str]]) -> dict:
    from bokeh.models import CheckboxGroup, NumericInput, Select

    first = next((k for k in ("ise:q", "ise") if k in names), names[0])
    margin = "plant_delay_margin_s:q" if "plant_delay_margin_s:q" in names else "(none)"
    y0 = grid_dims[1] if len(grid_dims) > 1 else "(none)"
    return {
        "metric": Select(title="quantity", value=first, options=names, name="metric", width=220),
        "xdim": Select(title="x", value=grid_dims[0], options=grid_dims, name="xdim", width=130),
        "ydim": Select(title="y", value=y0, options=[*grid_dims, "(none)"], name="ydim", width=130),
        "slicers": {
            d: Select(title=f"{d} at", value=labels[d][0], options=labels[d], name=f"slice:{d}")
            for d in grid_dims
        },
        "reqfield": Select(
            title="requirement: at least", value=margin, options=["(none)", *names],
            name="reqfield", width=220,
        ),
        "reqlim": NumericInput(
            title="limit", value=DEFAULT_DELAY_MARGIN_S if margin != "(none)" else 0.0,
            mode="float", name="reqlim", width=100,
        ),
        "bestsense": Select(
            title="best", value="min", options=["min", "max"], name="bestsense", width=80
        ),
        "logcolor": CheckboxGroup(labels=["log colour"], active=[0], name="logcolor"),
    }  # fmt: skip


def _map_figure(first: str) -> dict:
    from bokeh.models import (
        ColorBar,
        ColumnDataSource,
        FixedTicker,
        HoverTool,
        LinearColorMapper,
        Range1d,
        TapTool,
    )
    from bokeh.plotting import figure

    cells = ColumnDataSource(
        {"x": [], "y": [], "v": [], "cv": [], "combination": [], "xl": [], "yl": []},
        name="cells",
    )
    star = ColumnDataSource({"x": [], "y": [], "combination": []}, name="star")
    mapper = LinearColorMapper(palette=PALETTE, low=0, high=1, nan_color="#d0d0d0")
    fig = figure(
        width=620, height=520, x_range=Range1d(-0.5, 0.5), y_range=Range1d(-0.5, 0.5),
        tools="tap,pan,wheel_zoom,reset,save", name="map", toolbar_location="above",
    )  # fmt: skip
    fig.xaxis[0].ticker = FixedTicker(ticks=[])
    fig.yaxis[0].ticker = FixedTicker(ticks=[])
    fig.grid.visible = False
    rects = fig.rect(
        "x", "y", 1, 1, source=cells, line_color=None,
        fill_color={"field": "cv", "transform": mapper},
        nonselection_fill_alpha=0.75, selection_line_color="black", selection_line_width=2,
    )  # fmt: skip
    fig.scatter("x", "y", source=star, marker="star", size=22, fill_color="red", line_color="white")
    fig.select_one(TapTool).renderers = [rects]
    tips = [("combination", "@combination"), ("x", "@xl"), ("y", "@yl"), ("value", "@v{%.5g}")]
    fig.add_tools(HoverTool(renderers=[rects], tooltips=tips, formatters={"@v": "printf"}))
    colorbar = ColorBar(color_mapper=mapper, title=first)
    fig.add_layout(colorbar, "right")
    return {"fig": fig, "cells": cells, "star": star, "mapper": mapper, "colorbar": colorbar}


_HISTORY_PANELS = (
    ("rates (solid), references (dashed) and commands (dotted), rad/s",
     ("omega", "omega_ref", "command")),
    ("surfaces, rad", ("surfaces",)),
    ("selected adaptive weights (direct solid, indirect dashed), 1",
     ("weights_direct_selected", "weights_indirect_selected")),
)  # fmt: skip
_COLOURS = ("#1f77b4", "#d62728", "#2ca02c")
_DASH = {"omega_ref": "dashed", "command": "dotted", "weights_indirect_selected": "dashed"}


def _history_figures(series: list[str], hsel, T: int) -> list:
    """One figure per panel of ``_HISTORY_PANELS`` (rates and their references; surfaces)."""
    from bokeh.plotting import figure

    figs = []
    for title, fields in _HISTORY_PANELS:
        mine = [k for k in series if k.split(":")[0] in fields]
        if not mine:
            continue
        f = figure(width=620, height=240, title=f"{title}: click a cell", x_axis_label="time, s",
                   y_axis_label=title.rsplit(", ", 1)[1], name=f"history:{fields[0]}")  # fmt: skip
        for k in mine:
            field, _, comp = k.partition(":")
            col = _COLOURS[_HISTORY_COMPONENTS[field][1].index(comp) % 3]
            dash = _DASH.get(field, "solid")
            f.line("t", k, source=hsel, color=col, legend_label=k, line_dash=dash)
        f.legend.click_policy = "hide"
        f.legend.label_text_font_size = "8pt"
        figs.append(f)
    return figs if T > 0 else []


def _strip_figure(scenario_labels: list[str]) -> dict:
    """The per-scenario strip (``_STRIP_JS`` fills it): one point per scenario, its label on
    the axis, blue where the run is ok, red where it diverged, grey where it did not trim."""
    from bokeh.models import ColumnDataSource, FixedTicker, HoverTool, Range1d
    from bokeh.plotting import figure

    n = len(scenario_labels)
    strip = ColumnDataSource(
        {"x": [], "v": [], "status": [], "color": [], "scenario": [], "combination": []},
        name="strip",
    )
    ring = ColumnDataSource({"x": [], "v": []}, name="strip_binding")
    f = figure(width=620, height=300, x_range=Range1d(-0.5, n - 0.5), name="strip_figure",
               title="per scenario: click a cell", toolbar_location="above",
               tools="pan,wheel_zoom,reset,save")  # fmt: skip
    f.xaxis[0].ticker = FixedTicker(ticks=list(range(n)))
    f.xaxis[0].major_label_overrides = dict(enumerate(scenario_labels))
    f.xaxis[0].major_label_orientation = 0.9 if n > 4 else 0.0
    f.xaxis[0].axis_label = "scenario"
    dots = f.scatter("x", "v", source=strip, size=10, color="color")
    f.scatter("x", "v", source=ring, size=20, fill_alpha=0, line_color="black", line_width=2)
    tips = [("scenario", "@scenario"), ("combination", "@combination"), ("status", "@status"),
            ("value", "@v{%.5g}")]  # fmt: skip
    f.add_tools(HoverTool(renderers=[dots], tooltips=tips, formatters={"@v": "printf"}))
    return {"sfig": f, "strip": strip, "ring": ring}


def _sweep_layout(path: Path):
    from bokeh.layouts import column, row
    from bokeh.models import ColumnDataSource, CustomJS, Div

    from .dataset import open_sweep

    ds = open_sweep(path)
    grid_dims = list(ds["done"].dims)
    labels, axes = _grid_labels(ds, grid_dims)
    flat, names = _flat_arrays(ds, grid_dims, axes)
    robust_names = _robust_columns(path, flat, names)
    names += robust_names
    if not names:
        raise ValueError(f"{path} has no per-combination quantity to draw")
    flat_src = ColumnDataSource(flat, name="flat")
    ctl = _controls(names, grid_dims, labels)
    mp = _map_figure(ctl["metric"].value)
    hist_cols, times = _histories(ds, len(flat["combination"]))
    T = len(times)
    series = list(hist_cols)
    hsel = ColumnDataSource({"t": [], **{k: [] for k in series}}, name="hsel")
    hfigs = _history_figures(series, hsel, T)
    info = Div(text="<i>click a cell: its combination and values</i>", name="info", width=420,
               height=520, styles={"overflow-y": "auto"})  # fmt: skip
    fig = mp["fig"]
    redraw = CustomJS(
        args=dict(flat=flat_src, labels=labels, dims=grid_dims, xaxis=fig.xaxis[0],
                  yaxis=fig.yaxis[0], **ctl, **mp),
        code=_MAP_JS,
    )  # fmt: skip
    for k in ("metric", "xdim", "ydim", "reqfield", "bestsense", "reqlim"):
        ctl[k].js_on_change("value", redraw)
    for s in ctl["slicers"].values():
        s.js_on_change("value", redraw)
    ctl["logcolor"].js_on_change("active", redraw)
    mp["cells"].selected.js_on_change("indices", CustomJS(
        args=dict(cells=mp["cells"], flat=flat_src, names=names, axes=axes, info=info,
                  command_head=_simulate_command(ds), hist=ColumnDataSource(hist_cols), hsel=hsel,
                  series=series, T=T, times=times.tolist(), hfigs=hfigs),
        code=_CELL_JS,
    ))  # fmt: skip
    strip = []
    if robust_names:  # a file with scenarios: the strip of the chosen design point
        sp = _strip_figure(labels[grid_dims[-1]])
        strip_js = CustomJS(
            args=dict(cells=mp["cells"], star=mp["star"], flat=flat_src, metric=ctl["metric"],
                      nscen=ds.sizes[grid_dims[-1]], slabels=labels[grid_dims[-1]], **sp),
            code=_STRIP_JS,
        )  # fmt: skip
        mp["cells"].selected.js_on_change("indices", strip_js)
        ctl["metric"].js_on_change("value", strip_js)
        mp["star"].js_on_change("data", strip_js)
        strip = [sp["sfig"]]
    done = int(flat["done"].sum())
    omitted = (
        " The file's histories are too many to embed in a small page; `hafc plot FILE --kind "
        "time --select axis=value` draws a combination's."
        if "history_omega" in ds and T == 0
        else ""
    )
    title = Div(text=f"<h2>{ds.attrs.get('name', path.name)}</h2><p>{path.name}: {done} of "
                f"{len(flat['done'])} combinations done; grid "
                f"{' x '.join(f'{d} ({ds.sizes[d]})' for d in grid_dims)}. "
                f"{ds.attrs.get('description', '')}{omitted}</p>")  # fmt: skip
    controls = row(*(ctl[k] for k in ("metric", "xdim", "ydim", "reqfield", "reqlim",
                                      "bestsense", "logcolor")))  # fmt: skip
    layout = column(title, controls, row(*ctl["slicers"].values()), row(fig, info), *strip, *hfigs)
    return layout, redraw


def _simulate_command(ds) -> str:
    """``hafc simulate`` of the sweep's base config with its overrides (the page adds the
    combination's own parameters)."""
    config_path = str(ds.attrs.get("config_path") or "CONFIG.toml")
    overrides = json.loads(ds.attrs.get("spec_json", "{}")).get("overrides", {}) or {}
    sets = "".join(f" --set {k}={json.dumps(v)}" for k, v in overrides.items())
    return f"hafc simulate {config_path}{sets}"


def _histories(ds, n: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The rate, reference, command, surface and selected-weight histories (those the file
    stores) as columns of length n*T (combination-major)
    and their times (T,): thinned to at most MAX_HISTORY_SAMPLES samples, and further so that
    the page holds at most MAX_HISTORY_VALUES numbers (a large sweep's page stays small); none
    where even MIN_HISTORY_SAMPLES would not fit (the page then gives the command instead)."""
    fields = [f for f, (dim, _) in _HISTORY_COMPONENTS.items()
              if f"history_{f}" in ds and dim in ds[f"history_{f}"].dims]  # fmt: skip
    if not fields:
        return {}, np.zeros(0)
    t = np.asarray(ds["time"].values, np.float64)
    n_comp = sum(len(_HISTORY_COMPONENTS[f][1]) for f in fields)
    most = min(MAX_HISTORY_SAMPLES, MAX_HISTORY_VALUES // (n * n_comp))
    if most < MIN_HISTORY_SAMPLES:
        return {}, np.zeros(0)
    step = max(1, int(np.ceil(len(t) / most)))
    t = t[::step]
    grid = list(ds["done"].dims)
    cols = {}
    for field in fields:
        dim, comps = _HISTORY_COMPONENTS[field]
        v = ds[f"history_{field}"].isel(time=slice(None, None, step))
        v = np.asarray(v.transpose(*grid, "time", dim).values, np.float64)
        v = v.reshape(n * len(t), len(comps))
        for k, cname in enumerate(comps):
            cols[f"{field}:{cname}"] = v[:, k]
    return cols, t


_HISTORY_COMPONENTS = {  # the file's own labels (io/hdf5.py)
    "omega": ("rate", RATE_LABELS),
    "omega_ref": ("rate", RATE_LABELS),
    "command": ("rate", RATE_LABELS),
    "surfaces": ("surface", SURFACE_LABELS),
    "weights_direct_selected": ("weight_direct", WEIGHT_DIRECT_LABELS),
    "weights_indirect_selected": ("weight_indirect", WEIGHT_INDIRECT_LABELS),
}


def _tune_layout(path: Path):
    from bokeh.layouts import column, row
    from bokeh.models import Div

    from hafc_jax.tuning.spec import feasible_under, limits_in_use, predictor_of

    from .dataset import open_tune

    ds = open_tune(path)
    names = [str(x) for x in ds["parameter"].values]
    coords = json.loads(ds.attrs["coords"]) if "coords" in ds.attrs else ["lin"] * len(names)
    best = json.loads(ds.attrs["best"]) if "best" in ds.attrs else None
    limits = json.loads(ds.attrs["limits"])
    verify = json.loads(ds.attrs.get("verify", "{}")) or {}
    qn = [str(q) for q in ds["quantity"].values]
    in_use = limits_in_use(ds["constraint"].values, limits, verify)
    feasible = feasible_under(ds["quantities"].values, ds["status"].values, qn, in_use,
                              predictor_of(qn))  # fmt: skip
    figs = [_paths_figure(ds, names, coords, feasible, best)] if len(names) >= 2 else []
    side = _tune_history_figures(ds, qn, limits, verify.get("limits", {}))
    text = f"<h2>tune: {ds.attrs.get('name', path.name)}</h2><p>{path.name}; parameters "
    text += ", ".join(names) + ". "
    if best:
        text += "best: " + ", ".join(f"{k} = {v:.5g}" for k, v in best.get("params", {}).items())
        text += f"; J = {best.get('objective', float('nan')):.5g}"
    text += "</p>"
    return column(Div(text=text), row(*figs, column(*side))), None


def _paths_figure(ds, names: list, coords: list, feasible: np.ndarray, best: dict | None):
    """The search paths over the first two parameters, on the objective map where the file has
    one (a log coordinate drawn as the parameter itself on a log axis: exp of ln p)."""
    from bokeh.models import ColumnDataSource, HoverTool
    from bokeh.plotting import figure

    from hafc_jax.parameters import symbol

    shown = [np.exp if c == "log" else np.asarray for c in coords[:2]]
    m = figure(
        width=560, height=480, name="paths",
        title="search paths (start: square; best: star; rings: infeasible)"
        + ("" if "map_objective" in ds else "; [tune] map = n draws the objective map"),
        x_axis_label=symbol(names[0]), y_axis_label=symbol(names[1]),
        x_axis_type="log" if coords[0] == "log" else "linear",
        y_axis_type="log" if coords[1] == "log" else "linear",
    )  # fmt: skip
    if "map_objective" in ds:
        _draw_objective_map(m, ds, shown)
    x = ds["x"].values
    for k in range(ds.sizes["start"]):
        f = feasible[:, k]
        src = ColumnDataSource(
            {
                "x": shown[0](x[:, k, 0]),
                "y": shown[1](x[:, k, 1]),
                "iteration": np.arange(ds.sizes["iteration"]),
                "objective": ds["objective"].values[:, k],
                "feasible": f.astype(np.int32),
                "fill": np.where(f, "orange", "rgba(0,0,0,0)"),
            }
        )
        m.line("x", "y", source=src, color="white" if "map_objective" in ds else "black")
        r = m.scatter("x", "y", source=src, size=6, fill_color="fill", line_color="orange",
                      name=f"iterates:{k}")  # fmt: skip
        m.add_tools(
            HoverTool(
                renderers=[r],
                tooltips=[
                    ("start", str(k)),
                    ("iteration", "@iteration"),
                    ("J, (rad/s)^2 s", "@objective{%.5g}"),
                    ("feasible", "@feasible"),
                ],
                formatters={"@objective": "printf"},
            )
        )
        m.scatter(shown[0](x[:1, k, 0]), shown[1](x[:1, k, 1]), marker="square", size=9,
                  color="orange")  # fmt: skip
    if best:
        bx = x[best["iteration"], best["start"]]
        m.scatter([shown[0](bx[0])], [shown[1](bx[1])], marker="star", size=22,
                  color="red", name="best")  # fmt: skip
    return m


def _draw_objective_map(m, ds, shown: list) -> None:
    """log10 J on cells (so that a log axis maps them) and the feasible region's edge."""
    from bokeh.models import ColorBar, ColumnDataSource, LinearColorMapper

    z = np.log10(np.maximum(ds["map_objective"].values, 1e-300))
    xs, ys = ds["map_x"].values, ds["map_y"].values
    mapper = LinearColorMapper(palette=PALETTE, low=float(np.nanmin(z)), high=float(np.nanmax(z)))
    ex, ey = _cell_edges(xs), _cell_edges(ys)
    X, Y = np.meshgrid(np.arange(len(xs)), np.arange(len(ys)), indexing="ij")
    cells = ColumnDataSource({
        "left": shown[0](ex[X.ravel()]), "right": shown[0](ex[X.ravel() + 1]),
        "bottom": shown[1](ey[Y.ravel()]), "top": shown[1](ey[Y.ravel() + 1]),
        "z": z.ravel(),
    }, name="map_cells")  # fmt: skip
    m.quad(left="left", right="right", bottom="bottom", top="top", source=cells,
           fill_color={"field": "z", "transform": mapper}, line_color=None)  # fmt: skip
    m.add_layout(ColorBar(color_mapper=mapper, title="log10 J, J in (rad/s)^2 s"), "right")
    if "map_feasible" in ds:
        feas = ds["map_feasible"].values.T.astype(float)
        m.contour(shown[0](xs), shown[1](ys), feas, levels=[0.5], line_color="white",
                  line_width=2)  # fmt: skip


def _tune_history_figures(ds, qn: list, limits: list, used: dict) -> list:
    """The objective per iteration, and each constrained quantity per iteration with its limit
    (and, dotted, the limit in use after verification where that moved it)."""
    from bokeh.models import Span
    from bokeh.plotting import figure

    from hafc_jax.tuning.spec import CONSTRAINTS

    it = np.arange(ds.sizes["iteration"])
    j = figure(
        width=480,
        height=220,
        title="objective per iteration",
        y_axis_type="log",
        x_axis_label="iteration",
        y_axis_label="J, (rad/s)^2 s",
        name="objective",
    )
    for k in range(ds.sizes["start"]):
        j.line(it, ds["objective"].values[:, k])
    side = [j]
    for cname, lim in zip(ds["constraint"].values, limits, strict=False):
        q = CONSTRAINTS.get(str(cname), (str(cname),))[0]  # the constrained quantity
        if q not in qn:
            continue
        now = float(used.get(str(cname), lim))
        extra = f", {now:.4g} in use after verification" if now != lim else ""
        f = figure(width=480, height=200, title=f"{q} per iteration (limit {lim:g}{extra})",
                   x_axis_label="iteration", name=f"constraint:{cname}")  # fmt: skip
        for k in range(ds.sizes["start"]):
            f.line(it, ds["quantities"].values[:, k, qn.index(q)])
        f.add_layout(Span(location=float(lim), dimension="width", line_dash="dashed"))
        if now != lim:
            f.add_layout(Span(location=now, dimension="width", line_dash="dotted",
                              line_color="red"))  # fmt: skip
        side.append(f)
    return side


def _cell_edges(centres) -> np.ndarray:
    """The edges of cells centred on ``centres`` (midpoints; the ends extended by half a step)."""
    c = np.asarray(centres, np.float64)
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def write_report(path: str | Path, out: str | Path | None = None) -> Path:
    """Write the report of the sweep or tune file ``path`` to ``out`` (default: beside it,
    ``<stem>_report.html``) and return its path."""
    from bokeh.document import Document
    from bokeh.embed import file_html
    from bokeh.resources import INLINE

    from hafc_jax.io.tune_store import is_tune_file

    path = Path(path)
    out = Path(out) if out is not None else path.with_name(f"{path.stem}_report.html")
    if is_tune_file(path):
        layout, ready = _tune_layout(path)
    else:
        layout, ready = _sweep_layout(path)
    doc = Document()
    doc.add_root(layout)
    if ready is not None:
        doc.js_on_event("document_ready", ready)
    html = file_html(doc, INLINE, title=f"hafc report: {path.name}")
    tmp = out.with_name(out.name + ".partial")
    tmp.write_text(html, encoding="utf-8")
    tmp.replace(out)
    return out

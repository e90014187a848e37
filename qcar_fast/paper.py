"""``qcar-fast paper``: the seed study reproduced in one folder.

The 27-case grid, time histories for the three values of each swept parameter (the paper's
Figures 6-11), the metrics table, the sensitivity indices, the surface, main-effect and
conflict-diagram figures, and a Markdown report whose sentences are computed from the numbers.
Everything is written into a temporary folder that replaces the target only when complete, and
only a folder that an earlier ``paper`` wrote (it holds ``MARKER``) is ever replaced.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa

from qcar_fast import analysis, plots, store, tables
from qcar_fast import grid as grid_mod
from qcar_fast.engine import Physics, SolverConfig
from qcar_fast.model import PAPER_MIDDLE
from qcar_fast.simulate import simulate
from qcar_fast.sweep import write_grid

PAPER_SWEPT = ("k1", "b1", "mu")  # the paper's three parameters, in its order
TABLE_METRICS = (*analysis.EFFECT_METRICS, "settling_time")  # columns of metrics.csv
COMFORT = "body_acc_rms"  # the report's comfort metric (horizontal axis of its Pareto figure)
ROAD_HOLDING = "tire_defl_rms"  # its one road-holding metric, in text, tables and figures alike
SLIGHT_METRICS = ("body_acc_peak", COMFORT, "susp_travel_peak", ROAD_HOLDING)  # the "slight?" table
EFFECTS_PANELS = (COMFORT, "body_acc_peak", ROAD_HOLDING, "susp_travel_peak")  # effects.png
UNIT_TEXT = {"N*s/m": "N·s/m", "m/s^2": "m/s²", "m/s^1.75": "m/s^1.75", "1/s^2": "1/s²", "1": ""}  # as printed
SLIGHT = 0.05  # a main effect below 5 % of the metric's mean is called slight
HISTORY_T_END = 2.0  # [s] shown in the time-history figures (the response has settled)
MARKER = ".qcar-fast-paper"  # file in every paper output folder: `paper --force` replaces only those


def _middle_strings() -> dict[str, str]:
    """The paper's middle level of each swept parameter, as axis strings."""
    return {p: repr(PAPER_MIDDLE[p]) for p in PAPER_SWEPT}


def make_paper(out: Path, force: bool = False) -> list[Path]:
    """Write the whole study into folder ``out``; return the files written (final paths).

    Everything is built in a temporary folder unique to this run, beside ``out``, and swapped
    in at the end (``store.publish_marked_folder``); ``force`` replaces ``out`` only if it is an
    earlier ``paper`` output, holding ``MARKER`` (``store.check_marked_folder``: never the
    current folder or a parent; ``out`` is resolved first, so ``x/..`` is the folder it names).
    Without ``force`` the swap is exclusive: if ``out`` appeared meanwhile (another run), it is
    left as it is and this run's folder is removed.
    """
    given = Path(out)
    out = given.resolve()
    store.check_marked_folder(out, force, MARKER, "paper")
    names = store.publish_marked_folder(out, force, MARKER, "paper", _write_all)
    return [given / n for n in names]


def quantity(value: float, unit: str, digits: int = 6) -> str:
    """A value with its unit as engineers write it: '16000 N/m', '1400 N·s/m', '40 kg', '0.1 m',
    '2.25 m/s²'; never '1.6e+04' (``plots.number``); a dimensionless value has no unit."""
    text = UNIT_TEXT.get(unit, unit)
    return f"{plots.number(value, digits)} {text}" if text else plots.number(value, digits)


def _fmt(x: float) -> str:
    """A table cell: 4 significant digits, whole numbers whole, no exponent."""
    return plots.number(x, 4)


def _unit(column: str) -> str:
    return UNIT_TEXT.get(analysis.unit(column), analysis.unit(column))


def _head(column: str) -> str:
    """'`body_acc_rms` [m/s²]', '`lift_off_fraction` [-]' (``store.unit_label``)."""
    return f"`{column}` [{store.unit_label(_unit(column))}]"


def _levels(values: np.ndarray, unit: str) -> str:
    """'{16000, 20000, 24000} N/m'."""
    return "{" + ", ".join(plots.number(v) for v in values) + "}" + (f" {UNIT_TEXT.get(unit, unit)}" if unit else "")


def _markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _figure(name: str, caption: str) -> str:
    """A Markdown image link to a figure written beside report.md (a relative path)."""
    return f"![{caption}]({name})"


def _write_all(d: Path) -> list[str]:
    solver = SolverConfig()
    spec = grid_mod.GridSpec.paper(3)
    grid_path = d / "paper_grid.parquet"
    write_grid(spec, grid_path, solver, command="qcar-fast paper")
    table = store.read_table(grid_path)
    written = [grid_path.name]
    contact_path = d / "paper_grid_contact.parquet"
    contact_spec = grid_mod.GridSpec.paper(3)
    contact_spec = grid_mod.GridSpec(contact_spec.axes, Physics(tire="contact"))
    write_grid(contact_spec, contact_path, solver, command="qcar-fast paper (contact tire)")
    written.append(contact_path.name)
    contact = analysis.load_grid(contact_path)

    # metrics table
    cols = ["k1", "b1", "mu", *TABLE_METRICS, "lifts_off"]
    tables.write_table(table.select(cols), d / "metrics.csv")  # units in the header, as every CSV of the tool
    written.append("metrics.csv")

    # sensitivity
    sens = analysis.sensitivity(grid_path)
    (d / "sensitivity.json").write_text(json.dumps(sens.to_pylist(), indent=1) + "\n")
    written.append("sensitivity.json")

    # time histories: three values of one parameter, the others at their middle level
    middle = _middle_strings()
    history_solver = SolverConfig(dt=solver.dt, t_end=HISTORY_T_END)
    airborne: dict[str, list[float]] = {}  # per parameter, each run's time with F <= 0 [s]
    for p in PAPER_SWEPT:
        values = ",".join(repr(v) for v in spec.axis(p).values)
        hspec = grid_mod.GridSpec.from_strings({**middle, p: values}, 3)
        t, runs = simulate(hspec, history_solver)
        others = ", ".join(f"{q} = {plots.number(float(middle[q]))} {analysis.unit(q)}" for q in PAPER_SWEPT if q != p)
        labels = [f"{p} = {plots.number(r[p])} {analysis.unit(p)}" for r in runs]
        h = quantity(spec.axis("step_height").values[0], "m")
        fig = plots.histories(t, runs, labels, f"Step of {h}: effect of {p} ({others}, ms = 255 kg)", tire="linear")
        plots.save(fig, d / f"history_{p}.png")
        written.append(f"history_{p}.png")
        airborne[p] = [float(np.count_nonzero(r["airborne"]) * solver.dt) for r in runs]

    grid = analysis.load_grid(grid_path)
    for z in (COMFORT, ROAD_HOLDING):  # the others at their middle level; the lift-off note from the load ratio
        plots.save(plots.surface(grid, "k1", "b1", z), d / f"surface_{z}.png")
    fig = plots.effects(grid, list(EFFECTS_PANELS))
    plots.save(fig, d / "effects.png")
    # the paper's Figure 1 as `plot pareto` draws it: the 27 points labelled k1/b1/mu, the front, and the
    # carpet of constant k1 and constant b1 at mu = 40 kg
    points = analysis.conflict_points(grid_path, COMFORT, ROAD_HOLDING)
    carpet = analysis.carpet_slice(points, "k1", "b1", {"mu": 40.0})
    labels, key = plots.point_labels({p: points.params[p] for p in PAPER_SWEPT})
    fig = plots.pareto(points.x, points.y, points.front, points.lifts_off, COMFORT, ROAD_HOLDING,
                       "the paper's 27 cases", carpet=carpet, labels=labels, labels_key=key,
                       held_levels=points.levels, conditions=plots.conditions_text(grid.fixed))  # fmt: skip
    plots.save(fig, d / "pareto.png")
    written += [f"surface_{COMFORT}.png", f"surface_{ROAD_HOLDING}.png", "effects.png", "pareto.png"]

    iso, iso_files = _iso8608_view(d)
    written += iso_files
    text = _report(table, sens, grid, airborne) + _contact_section(grid, contact) + iso
    (d / "report.md").write_text(text)
    written.append("report.md")
    return written


def _by_parameter(verdicts: list[tuple[float, str, str, float]]) -> str:
    """'b1 moves `tire_defl_rms` by -12%, `body_acc_peak` by +27%; k1 moves ...': one clause per
    parameter, its metrics in falling order of effect."""
    clauses = []
    for p in dict.fromkeys(v[2] for v in verdicts):
        mine = [f"`{m}` by {c:+.0%}" for _, m, q, c in verdicts if q == p]
        tail = mine[0] if len(mine) == 1 else ", ".join(mine[:-1]) + " and " + mine[-1]
        clauses.append(f"{p} moves {tail}")
    return "; ".join(clauses)


def _history_sentences(table: pa.Table, airborne: dict[str, list[float]]) -> list[str]:
    """One paragraph per history figure, each in its own sentence form, computed from the 5 s
    metrics of the three runs (the others at their middle level) and their time with F <= 0."""
    rows = table.select(["k1", "b1", "mu", COMFORT, ROAD_HOLDING]).to_pylist()
    mid = {p: float(_middle_strings()[p]) for p in PAPER_SWEPT}
    out = []
    for n, p in enumerate(PAPER_SWEPT):
        line = sorted((r for r in rows if all(r[q] == mid[q] for q in PAPER_SWEPT if q != p)), key=lambda r: r[p])
        lo, hi = line[0], line[-1]
        a0, a1 = lo[COMFORT], hi[COMFORT]
        r0, r1 = lo[ROAD_HOLDING], hi[ROAD_HOLDING]
        ca, cr = a1 / a0 - 1, r1 / r0 - 1
        u = analysis.unit(p)
        p0, p1 = quantity(lo[p], u), quantity(hi[p], u)
        t0, t1 = (quantity(1000 * v, "ms", 3) for v in (airborne[p][0], airborne[p][-1]))
        word = {"k1": "A stiffer spring", "b1": "More damping", "mu": "A heavier wheel"}[p]
        trade = "trading one for the other" if ca * cr < 0 else "moving both the same way"
        forms = (
            f"From {p} = {p0} to {p1} the RMS body acceleration goes from {quantity(a0, 'm/s^2', 3)} to "
            f"{quantity(a1, 'm/s^2', 3)} ({ca:+.0%}) and the RMS tire deflection from {quantity(1000 * r0, 'mm', 4)} "
            f"to {quantity(1000 * r1, 'mm', 4)} ({cr:+.0%}); the glued tire would be off the ground for {t0} and {t1}.",
            f"{word} ({p1} instead of {p0}) changes road holding by {cr:+.0%} and comfort by {ca:+.0%}, "
            f"{trade}; the interval in which the glued tire would be off the ground lasts {t0} at the low "
            f"and {t1} at the high value.",
            f"How long would the wheel leave the ground? {t0} with {p} = {p0}, {t1} with {p1}. Comfort moves "
            f"by {ca:+.0%} between the two and `{ROAD_HOLDING}` by {cr:+.0%}.",
        )
        out += [forms[n % len(forms)], "", _figure(f"history_{p}.png", f"Time histories, three values of {p}"), ""]
    return out


def _report(table: pa.Table, sens: pa.Table, grid: analysis.GridArrays, airborne: dict[str, list[float]]) -> str:
    """The study's report.md text up to its contact-tire section, section by section."""
    records = sens.to_pylist()
    parts = [
        *_introduction(table, grid),
        *_slight_effects(grid, records),
        *_figures_and_histories(table, airborne),
        *_lift_off(table),
        *_sensitivity_section(records),
        *_case_table(table),
    ]
    return "\n".join(parts)


def _introduction(table: pa.Table, grid: analysis.GridArrays) -> list[str]:
    """The title, the model and grid the study ran, and the metrics it calls road holding and comfort."""
    h = float(table["step_height"][0].as_py())
    fixed = grid.fixed
    swept = ", ".join(f"{p} in {_levels(grid.levels[p], analysis.unit(p))}" for p in PAPER_SWEPT)
    solver = SolverConfig()
    return [
        "# The seed study, reproduced by qcar-fast",
        "",
        f"Quarter car, ms = {quantity(fixed['ms'], 'kg')}, k2 = {quantity(fixed['k2'], 'N/m')}, "
        f"b2 = {quantity(fixed['b2'], 'N*s/m')}, ideal {quantity(h, 'm')} step at t = 0, RK4 with "
        f"dt = {quantity(solver.dt * 1000, 'ms')} over {quantity(solver.t_end, 's')}; {swept}: "
        f"{table.num_rows} cases. Files: `paper_grid.parquet` (all metrics), `metrics.csv`, `sensitivity.json`, "
        "and the figures below.",
        "",
        f"**Road holding** is measured by one metric throughout the step study, `{ROAD_HOLDING}` (RMS tire "
        "deflection x2 − w "
        f"over the {quantity(solver.t_end, 's')}; with this linear tire and b2 = 0 the RMS dynamic tire load is "
        f"k2 times it), the same one on the vertical axis of the Pareto figure and in the road-holding surface. "
        f"**Comfort** is `{COMFORT}`. `tire_load_ratio_peak` (peak dynamic unloading over the static tire "
        "load) serves only as the lift-off test: above 1 the wheel leaves the ground.",
        "",
    ]


def _slight_effects(grid: analysis.GridArrays, records: list[dict]) -> list[str]:
    """The section "Is the effect slight?": each main effect as a fraction of its metric's mean, and the verdict."""
    parts = [
        "## Is the effect slight?",
        "",
        "The paper concludes that k1, b1 and mu have a slight effect on comfort and road holding. "
        "Main effect of each parameter from its lowest to its highest level, as a fraction of the "
        f"metric's mean over the grid (called slight below {SLIGHT:.0%}):",
        "",
    ]
    rows = []
    verdicts = []
    for m in SLIGHT_METRICS:
        mean = float(np.mean(grid.metrics[m]))
        cells = [_head(m), _fmt(mean)]
        for p in PAPER_SWEPT:
            rec = [r for r in records if r["metric"] == m and r["parameter"] == p][0]
            change = (rec["main_effect_high"] - rec["main_effect_low"]) / mean
            cells.append(f"{change:+.1%} (S1 {rec['first_order']:.2f})")
            if abs(change) >= SLIGHT:
                verdicts.append((abs(change), m, p, change))
        rows.append(cells)
    parts.append(_markdown_table(["metric", "mean", "k1 low->high", "b1 low->high", "mu low->high"], rows))
    parts.append("")
    if verdicts:
        verdicts.sort(reverse=True)
        parts.append(
            f"Not everywhere slight: {_by_parameter(verdicts)}. In variance terms, {_dominant(records)}. "
            "Where an effect stays below the threshold the paper's reading holds."
        )
    else:
        parts.append(
            f"Every main effect is below {SLIGHT:.0%} of its metric's mean: the paper's 'slight effect' holds."
        )
    return parts


def _dominant(records: list[dict]) -> str:
    """Which parameter explains the most of the variance of comfort and of road holding, as words."""
    tops = []
    for m in (COMFORT, ROAD_HOLDING):
        s1 = {r["parameter"]: r["first_order"] for r in records if r["metric"] == m}
        top = max(s1, key=s1.get)
        tops.append((top, s1[top], m))
    (p0, s0, m0), (p1, s1_, m1) = tops
    if p0 == p1:
        return f"{p0} alone explains {s0:.0%} of the variance of `{m0}` and {s1_:.0%} of that of `{m1}`"
    return f"{p0} alone explains {s0:.0%} of the variance of `{m0}`, {p1} {s1_:.0%} of that of `{m1}`"


def _figures_and_histories(table: pa.Table, airborne: dict[str, list[float]]) -> list[str]:
    """The main-effect, surface and Pareto figures, then the time histories with their sentences."""
    return [
        "",
        _figure("effects.png", "Main effects of k1, b1 and mu"),
        "",
        f"The surfaces hold mu at its middle level, {quantity(40, 'kg')}:",
        "",
        _figure(f"surface_{COMFORT}.png", f"{COMFORT} over k1 and b1"),
        _figure(f"surface_{ROAD_HOLDING}.png", f"{ROAD_HOLDING} over k1 and b1"),
        "",
        f"Comfort against road holding (the paper's Figure 1), `{COMFORT}` against `{ROAD_HOLDING}`: every case "
        f"labelled k1/b1/mu, lines of constant k1 and constant b1 at mu = {quantity(40, 'kg')}, and the Pareto front:",
        "",
        _figure("pareto.png", "Comfort vs road holding, the 27 cases"),
        "",
        "## Time histories (the paper's Figures 6-11)",
        "",
        "Each figure varies one parameter over its three levels with the other two at their middle "
        "level; its top row is the first half second, where the runs differ, the bottom row the whole "
        f"{quantity(HISTORY_T_END, 's')}.",
        "",
        *_history_sentences(table, airborne),
    ]


def _lift_off(table: pa.Table) -> list[str]:
    """The section "Wheel lift-off": how far the tire unloads, how many cases lift off, below which step none does."""
    ratio = table["tire_load_ratio_peak"].to_numpy()
    lifts = int(np.sum(table["lifts_off"].to_numpy(zero_copy_only=False)))
    h = float(table["step_height"][0].as_py())
    return [
        "## Wheel lift-off",
        "",
        f"The peak dynamic tire unloading is {_fmt(ratio.min())} to {_fmt(ratio.max())} times the static "
        f"tire load: the linear model predicts that the wheel leaves the ground in {lifts} of the "
        f"{table.num_rows} cases. The model keeps the tire glued to the road, so every metric after "
        "that instant describes a physically impossible state (a tire pulling the wheel down). "
        f"Because the model is linear the ratio scales with the step: a step below "
        f"{quantity(round(h / ratio.max() * 1000), 'mm')} keeps all {table.num_rows} cases on the ground.",
        "",
    ]


def _sensitivity_section(records: list[dict]) -> list[str]:
    """The variance-based indices and centre elasticities of the comfort, road-holding and settling metrics."""
    parts = [
        "## Sensitivity (variance-based, exact on the 3x3x3 grid)",
        "",
        "First-order (S1) and total (ST) indices from the ANOVA decomposition of the full-factorial "
        "grid, which is exact on the grid: no sampling noise. Elasticity: d ln(metric) / d ln(parameter) "
        "at the centre ("
        + ", ".join(f"{p} = {quantity(float(_middle_strings()[p]), analysis.unit(p))}" for p in PAPER_SWEPT)
        + ").",
        "",
    ]
    srows = [
        [f"`{r['metric']}`", r["parameter"], f"{r['first_order']:.3f}", f"{r['total']:.3f}", _fmt(r["elasticity"])]
        for r in records
        if r["metric"] in SLIGHT_METRICS + ("settling_time",)
    ]
    parts.append(_markdown_table(["metric", "parameter", "S1", "ST", "elasticity"], srows))
    return parts


def _case_table(table: pa.Table) -> list[str]:
    """Every case's parameters and metrics, one row each."""
    parts = [
        "",
        f"## Metrics of the {table.num_rows} cases",
        "",
    ]
    shown = [*SLIGHT_METRICS, "settling_time", "tire_load_ratio_peak"]
    trows = []
    for rec in table.select(["k1", "b1", "mu", *shown, "lifts_off"]).to_pylist():
        trows.append(
            [_fmt(rec["k1"]), _fmt(rec["b1"]), _fmt(rec["mu"])]
            + [_fmt(rec[m]) for m in shown]
            + ["yes" if rec["lifts_off"] else "no"]
        )
    head = ["k1 [N/m]", "b1 [N·s/m]", "mu [kg]"] + [f"{m} [{_unit(m) or '-'}]" for m in shown] + ["lifts off"]
    parts.append(_markdown_table(head, trows))
    parts.append("")
    return parts


# compared between the glued and the contact tire: comfort, working space, the road-holding metric,
# and the airborne time (with contact the load ratio is 1 in every case, so it is left out)
CONTACT_METRICS = (
    "body_acc_peak",
    "body_acc_rms",
    "susp_travel_peak",
    "tire_defl_rms",
    "airborne_time",
)


def _effect(grid: analysis.GridArrays, metric: str, p: str) -> float:
    """Main effect of ``p`` from its lowest to its highest level, as a fraction of the mean."""
    curve = analysis.main_effects(np.asarray(grid.metrics[metric]))[grid.swept.index(p)]
    return float((curve[-1] - curve[0]) / np.mean(grid.metrics[metric]))


def _contact_section(linear: analysis.GridArrays, contact: analysis.GridArrays) -> str:
    """The 27 cases with the tire that can leave the ground, against the glued one."""
    air = np.asarray(contact.metrics["airborne_time"])
    ratio = np.asarray(contact.metrics["tire_load_ratio_peak"])
    rows, changed = [], []
    for m in CONTACT_METRICS:
        a, b = np.asarray(linear.metrics[m]), np.asarray(contact.metrics[m])
        cells = [_head(m), _fmt(float(a.mean())), _fmt(float(b.mean())), f"{b.mean() / a.mean() - 1:+.0%}"]
        for p in PAPER_SWEPT:
            ea, eb = _effect(linear, m, p), _effect(contact, m, p)
            cells.append(f"{ea:+.0%} -> {eb:+.0%}")
            if abs(ea) >= SLIGHT and abs(eb) < SLIGHT or abs(ea) < SLIGHT and abs(eb) >= SLIGHT or ea * eb < 0:
                changed.append(f"- {p} on `{m}`: {ea:+.0%} glued, {eb:+.0%} with contact")
        rows.append(cells)
    n = air.size
    parts = [
        "",
        "## The glued tire against one that can leave the ground",
        "",
        f"The same {n} cases with `--tire contact` (`paper_grid_contact.parquet`): the tire force is "
        "max(0, Fs + k2·(w − x2)), so the wheel leaves the road instead of being pulled down. Every case "
        f"is airborne for a while: {quantity(air.min() * 1000, 'ms', 2)} to {quantity(air.max() * 1000, 'ms', 2)} "
        f"(mean {quantity(air.mean() * 1000, 'ms', 2)}) after the step. Means over the {n} cases and the main "
        "effect of each parameter from its lowest to its highest level (as a fraction of the mean), "
        "glued -> contact:",
        "",
        _markdown_table(
            ["metric", "glued mean", "contact mean", "change", "k1 effect", "b1 effect", "mu effect"], rows
        ),
        "",
        f"Road holding is still `{ROAD_HOLDING}` here. The lift-off test `tire_load_ratio_peak` reads "
        f"{_fmt(float(ratio.min()))} in every contact case (the wheel is off the ground at its peak), which is why "
        "it is not in the table; `airborne_time` says for how long, and in the glued model it is the time the "
        "tire would be pulling the wheel down.",
        "",
    ]
    if changed:
        parts.append(
            f"Conclusions that change with the physical tire (an effect crossing the {SLIGHT:.0%} threshold "
            "or changing sign):"
        )
        parts += ["", *changed]
    else:
        parts.append(
            f"No main effect crosses the {SLIGHT:.0%} threshold or changes sign: the paper's ranking of the "
            "parameters survives the physical tire, though the magnitudes above change."
        )
    parts.append("")
    return "\n".join(parts)


ISO_CLASS, ISO_SPEED = "C", 20.0  # the random road of the paper's class-C view [-, m/s]
ISO_COMFORT = "body_acc_wk_rms"  # comfort on the random road: ISO 2631-1 weighted a_w
ISO_ROAD_HOLDING = "tire_load_ratio_rms"  # road holding on the random road (the conflict diagram's)
ISO_ROWS = ("body_acc_rms", ISO_COMFORT, "susp_travel_rms", ROAD_HOLDING, ISO_ROAD_HOLDING, "lift_off_fraction")


def _iso8608_view(d: Path) -> tuple[str, list[str]]:
    """The 27 cases on an ISO 8608 class C road at 20 m/s, in closed form (frequency.py):
    weighted comfort, road holding as the dynamic tire load over the static one, working space,
    and the conflict diagram over k1 and b1 at mu = 40 kg with that slice's Pareto front."""
    from qcar_fast import frequency

    physics = Physics(road="iso8608", road_class=ISO_CLASS)
    spec = grid_mod.GridSpec.from_strings({"speed": repr(ISO_SPEED)}, 3, physics)
    path = d / "paper_iso8608_C.parquet"
    frequency.write_frequency(spec, path, command="qcar-fast paper (ISO 8608 class C, 20 m/s)")
    table = store.read_table(path)
    cols = {name: table[name].to_numpy() for name in table.column_names}
    mid = cols["mu"] == 40.0
    k1 = np.unique(cols["k1"])
    b1 = np.unique(cols["b1"])
    shape = (len(k1), len(b1))
    order = np.lexsort((cols["b1"][mid], cols["k1"][mid]))
    x = cols[ISO_COMFORT][mid][order].reshape(shape)
    y = cols[ISO_ROAD_HOLDING][mid][order].reshape(shape)
    front = analysis.pareto_mask(x.ravel(), y.ravel()).reshape(shape)
    road = f"ISO 8608 class {ISO_CLASS} road at {quantity(ISO_SPEED, 'm/s')}"
    fig = plots.carpet(
        x, y, k1, b1, (ISO_COMFORT, ISO_ROAD_HOLDING, "k1", "b1"),
        f"{road}, mu = {quantity(40, 'kg')}: comfort vs road holding", front=front,
    )  # fmt: skip
    plots.save(fig, d / "conflict_iso8608_C.png")
    rows = []
    for name in ISO_ROWS:
        v = cols[name]
        low, high = v[cols["b1"] == b1[0]].mean(), v[cols["b1"] == b1[-1]].mean()
        rows.append([_head(name), _fmt(float(v.min())), _fmt(float(v.max())), _fmt(float(low)), _fmt(float(high))])
    best = int(np.argmin(cols[ISO_COMFORT]))
    grip = int(np.argmin(cols[ISO_ROAD_HOLDING]))
    on_front = ", ".join(f"{_fmt(float(k1[i]))}/{_fmt(float(b1[j]))}" for i, j in zip(*np.nonzero(front), strict=True))
    parts = [
        "",
        f"## On a random road: ISO 8608 class {ISO_CLASS} at {quantity(ISO_SPEED, 'm/s')}",
        "",
        "The same 27 cases, stationary, in closed form (the Lyapunov equation of the linear model, with the "
        "ISO 2631-1 Wk filter for the weighted comfort; `paper_iso8608_C.parquet`). Range over the 27 cases, "
        "and the mean at the lowest and highest damping:",
        "",
        _markdown_table(
            ["metric", "min", "max", f"b1 = {quantity(b1[0], 'N*s/m')}", f"b1 = {quantity(b1[-1], 'N*s/m')}"], rows
        ),
        "",
        f"On this road road holding is `{ISO_ROAD_HOLDING}`, the RMS dynamic tire load over the static load "
        "Fs = (ms + mu)·g, as the field draws the conflict on random roads: the share of the wheel's weight "
        f"the road takes away and gives back. With b2 = 0 the dynamic load is k2·(x2 − w), so it equals "
        f"k2·`{ROAD_HOLDING}`/Fs and orders the cases as `{ROAD_HOLDING}` does at a given mu; across mu it "
        "also weighs each wheel's own static load. "
        f"The weighted comfort is best at k1 = {quantity(cols['k1'][best], 'N/m')}, "
        f"b1 = {quantity(cols['b1'][best], 'N*s/m')}, mu = {quantity(cols['mu'][best], 'kg')} "
        f"(a_w = {quantity(cols[ISO_COMFORT][best], 'm/s^2', 3)}); road holding is best at "
        f"k1 = {quantity(cols['k1'][grip], 'N/m')}, b1 = {quantity(cols['b1'][grip], 'N*s/m')}, "
        f"mu = {quantity(cols['mu'][grip], 'kg')} ({_fmt(float(cols[ISO_ROAD_HOLDING][grip]))} of Fs). "
        f"The conflict diagram draws `{ISO_COMFORT}` against `{ISO_ROAD_HOLDING}` with lines of constant k1 "
        f"and constant b1 at mu = {quantity(40, 'kg')}; its Pareto front ({int(front.sum())} of "
        f"{front.size} cases, k1/b1 in N/m and N·s/m: {on_front}) is highlighted:",
        "",
        _figure("conflict_iso8608_C.png", f"Conflict diagram, ISO 8608 class {ISO_CLASS}"),
        "",
    ]
    return "\n".join(parts), [path.name, "conflict_iso8608_C.png"]

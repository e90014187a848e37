"""The commands that read a file: query, sensitivity, describe, report and explore.  None of
them loads the compiler (numba): they read, compute in the library and print.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from qcar_fast import escape
from qcar_fast.cli import design
from qcar_fast.cli.common import (
    QuietOpt,
    complete_column,
    complete_columns,
    complete_metrics,
    emit,
    note,
    split_list,
    user_errors,
)
from qcar_fast.cli.options import FileArg
from qcar_fast.formats import Format
from qcar_fast.model import ParameterError

if TYPE_CHECKING:  # pyarrow and the readers load inside the commands (a light --help)
    import pyarrow as pa

TABLE_ROWS = 50  # query --format table prints at most this many rows, then says how many more there are


class PlotlyMode(str, Enum):  # explore --plotly (explore.PLOTLY_MODES)
    inline = "inline"
    cdn = "cdn"


def _chain(first: pa.RecordBatch | None, rest: Iterator[pa.RecordBatch]) -> Iterator[pa.RecordBatch]:
    if first is not None:
        yield first
    yield from rest


FormatOpt = Annotated[
    Format | None,
    typer.Option(
        "--format",
        case_sensitive=False,
        help="What is printed: aligned table, CSV, JSON or ndjson (one JSON object per line) [default: table; "
        "with -o, the format its extension names].",
    ),
]
PlainHeaderOpt = Annotated[
    bool,
    typer.Option(
        "--plain-header",
        help="CSV header of bare column names (k1, body_acc_rms) instead of names with units "
        "(body_acc_rms [m/s^2]), for tools that select columns by name; describe --format json lists the units.",
    ),
]


def _out_format(out: Path | None, fmt: Format | None, suffixes: Sequence[str], what: str) -> Format | None:
    """The format of ``-o FILE`` by its extension (None for .parquet), refusing one that is not
    in ``suffixes`` or that contradicts an explicit ``--format``; with no ``-o``, ``--format``
    (table by default).  Asked before any work."""
    from qcar_fast import store, tables

    if out is None:
        return fmt or Format.table
    store.check_suffix(out, suffixes, what)
    named = tables.suffix_format(out)
    if fmt is not None and fmt is not named:
        raise ParameterError(
            f"--format {fmt.value} and -o {out.name} disagree: -o writes the format its extension names "
            f"({', '.join(suffixes)}); drop --format"
        )
    return named


def query(
    file: FileArg,
    where: Annotated[
        str | None,
        typer.Option(
            help='One condition over the file\'s columns, e.g. "k1 > 20000 and airborne_time < 0.025": '
            "comparisons, and/or/not, + - * / % **, between, in (...), is [not] null, case, casts to "
            "numbers, math functions (abs, sqrt, ln, ...). Nothing else: no statements, subqueries or "
            "table functions."
        ),
    ] = None,
    columns: Annotated[
        str | None,
        typer.Option(
            metavar="COLUMNS", help="Comma-separated columns to show [default: all].", autocompletion=complete_columns
        ),
    ] = None,
    sort: Annotated[
        str | None, typer.Option(metavar="COLUMN", help="Column to sort by.", autocompletion=complete_column)
    ] = None,
    desc: Annotated[bool, typer.Option(help="Sort descending.")] = False,
    limit: Annotated[int | None, typer.Option(min=0, help="Output at most this many rows.")] = None,
    best: Annotated[
        str | None,
        typer.Option(
            metavar="COLUMN",
            help="Metric to minimise subject to --where (one row unless --limit).",
            autocompletion=complete_column,
        ),
    ] = None,
    maximize: Annotated[bool, typer.Option(help="With --best: maximise instead.")] = False,
    fmt: FormatOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--out",
            help="Write the rows here instead of printing them, as .csv, .json or .ndjson/.jsonl (by extension).",
        ),
    ] = None,
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")] = False,
    plain_header: PlainHeaderOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Filter, sort and select rows of a grid file.

    CSV and JSON stream every row, in batches (memory stays bounded for any number of rows);
    the table shows the first 50 rows, then says how many more there are. FILE is one
    path, read as written (a name with * or ? is that name, not a pattern).

    Examples:

    
      qcar-fast query g.parquet --where "k1 > 20000 and not lifts_off" --sort body_acc_rms --limit 10
      qcar-fast query g.parquet --best body_acc_rms --where "tire_load_ratio_peak < 2" --format json
      qcar-fast query g.parquet --where "b1 >= 1400" -o rows.csv
    """
    import pyarrow as pa

    from qcar_fast import analysis, store, tables

    with user_errors():
        chosen = _out_format(out, fmt, (".csv", ".json", ".ndjson", ".jsonl"), "query rows")  # before the query
        if out is not None:
            store.check_writable(out, force)
        with analysis.query_batches(file, where, split_list(columns), sort, desc, limit, best, maximize) as result:
            batches = iter(result)
            first = next(batches, None)
            if first is None and best is not None:
                raise ParameterError(f"no row satisfies --where {where!r}")
            units = tables.file_units(file)
            if out is None:
                emit(_chain(first, batches), result.schema.names, chosen, TABLE_ROWS, units, plain_header)
                return
            rows = pa.RecordBatchReader.from_batches(result.schema, _chain(first, batches))
            tables.write_table(rows, out, force, units=units, plain_header=plain_header)
    note(f"wrote {out}", err=True)


def sensitivity(
    file: FileArg,
    metrics: Annotated[
        str | None,
        typer.Option(
            metavar="METRICS", help="Comma-separated metrics [default: all].", autocompletion=complete_metrics
        ),
    ] = None,
    fmt: FormatOpt = None,
    curves: Annotated[
        bool, typer.Option(help="Show the main-effect curves (mean at every level) instead of the indices.")
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            "-o", "--out", help="Write the table here instead of printing it: .csv, .json or .parquet, by extension."
        ),
    ] = None,
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")] = False,
    method: Annotated[
        str, typer.Option(help="anova (exact, grid files), sobol (SALib, evaluated Saltelli designs) or auto.")
    ] = "auto",
    second_order: Annotated[bool, typer.Option(help="--method sobol: second-order indices too.")] = False,
    plain_header: PlainHeaderOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """How much each swept parameter matters, per metric.

    First-order and total variance indices from the exact ANOVA decomposition of the
    full-factorial grid (no sampling noise), the main effect at the lowest and highest level,
    and the elasticity d ln(metric)/d ln(parameter) at the grid centre.  On an evaluated Saltelli
    design (sample --design saltelli, then evaluate; --method auto picks it) SALib's Sobol'
    first-order and total indices with 95 % bootstrap confidence intervals instead.

    Examples:

    
      qcar-fast sensitivity g.parquet
      qcar-fast sensitivity g.parquet --metrics body_acc_rms,airborne_time --format csv
      qcar-fast sensitivity g.parquet --curves -o curves.parquet
    """
    from qcar_fast import analysis, store, tables

    with user_errors():
        chosen = split_list(metrics)
        fmt_out = _out_format(out, fmt, (".csv", ".json", ".parquet"), "sensitivity tables")  # before any work
        if out is not None:
            store.check_writable(out, force)
        table = design.sensitivity_table(file, chosen, method, second_order, curves)  # sobol; None: anova
        if table is None:
            table = analysis.main_effect_curves(file, chosen) if curves else analysis.sensitivity(file, chosen)
        if out is None:
            emit(table.to_batches(), table.column_names, fmt_out, plain_header=plain_header)
            return
        tables.write_table(table, out, force, plain_header=plain_header)
    note(f"wrote {out}", err=True)


def _say(text: str) -> None:
    """One line of output that may hold strings from a file: control characters shown as
    escapes (``escape.terminal``), so no file clears the screen or sets the window title."""
    typer.echo(escape.one_line(text))


def describe(
    file: FileArg,
    fmt: Annotated[
        Format,
        typer.Option(
            "--format",
            case_sensitive=False,
            help="table: the text for people; json: one object (rows, kind, version, command, solver, road, laws, "
            "axes with units and levels, lift-off, columns with units and descriptions, study), for jq and scripts; "
            "ndjson: that object on one line; csv: the columns, their units and descriptions.",
        ),
    ] = Format.table,
    quiet: QuietOpt = False,
) -> None:
    """What a grid file holds (or a frequency file, or simulate's histories): its columns with
    units, the swept axes and their levels, the solver, road and laws, the version and command
    that wrote it, its rows, and lift-off.

    Examples:

    
      qcar-fast describe qcar_grid_n100.parquet
      qcar-fast describe g.parquet --format json | jq '.columns[] | [.name, .unit]'
      qcar-fast simulate -o h.parquet && qcar-fast describe h.parquet
    """
    import pyarrow as pa

    from qcar_fast import describe as describe_mod

    with user_errors():
        description = describe_mod.read_description(file)
        if fmt is Format.table:
            for line in description.lines():
                _say(line)
            return
        doc = description.as_dict()
    if fmt is Format.csv:  # a file's text through the CSV sink's escaping (tables.csv_column)
        names = ["name", "unit", "description"]
        table = pa.table({n: [c[n] for c in doc["columns"]] for n in names})  # type: ignore[index]
        emit(table.to_batches(), names, fmt, plain_header=True)
    else:
        typer.echo(json.dumps(doc, indent=1 if fmt is Format.json else None, ensure_ascii=True))


def explore(
    file: FileArg,
    out: Annotated[
        Path, typer.Option("-o", "--out", help="The page to write (.html, self-contained: no server, no network).")
    ] = Path("explore.html"),
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")] = False,
    max_points: Annotated[
        int,
        typer.Option(
            min=2,
            help="Most levels kept per swept parameter (evenly spaced in index, both ends kept); fewer if the "
            "page would exceed its 10 MB budget.",
        ),
    ] = 25,
    plotly: Annotated[
        PlotlyMode,
        typer.Option(
            case_sensitive=False,
            help="inline: plotly.js inside the page (self-contained, about 4.7 MB); cdn: a link to plotly's CDN "
            "(a small page that needs the network when opened).",
        ),
    ] = PlotlyMode.inline,
    quiet: QuietOpt = False,
) -> None:
    """An interactive explorer of a grid file in one HTML page (self-contained by default).

    Pick a metric and the two swept parameters on the axes, move a slider for each other swept
    parameter, and see the heat map with contours, the side where the wheel lifts off shaded
    red behind its boundary (tire_load_ratio_peak = 1, or the lifts_off flag); hover for values
    with units. The plot fills the window; its axes span exactly the swept range, log-spaced
    levels on log axes. The page holds plotly.js (or, with --plotly cdn, links to it) and the
    file's values at the kept levels (float32), which it lists; it stays within 10 MB.

    Examples:

    
      qcar-fast explore qcar_grid_n100.parquet -o explore.html
      qcar-fast explore big/ -o big.html --max-points 15
      qcar-fast explore g.parquet -o small.html --plotly cdn --force
    """
    from qcar_fast import explore as explore_mod

    with user_errors():
        summary = explore_mod.write_explorer(file, out, max_points, force, plotly.value)
    kept = ", ".join(f"{p} {k} of {n}" for p, (k, n) in summary.kept.items())
    size = f"{summary.page_bytes / 1e6:.1f} MB" if summary.page_bytes >= 1e6 else f"{summary.page_bytes / 1e3:.0f} kB"
    note(f"wrote {summary.path} ({size}; levels kept: {kept})")


def report(
    file: FileArg,
    out: Annotated[
        Path | None,
        typer.Option("-o", "--out", help="Report folder [default: report_<name of FILE>]."),
    ] = None,
    force: Annotated[
        bool, typer.Option("-f", "--force", help="Replace the folder if an earlier report wrote it.")
    ] = False,
    quiet: QuietOpt = False,
) -> None:
    """A Markdown report of a grid file or dataset: what was swept (with units), the row count,
    whether and where the wheel lifts off, the best combination for the main metrics, the
    sensitivity table, a main-effects and a surface figure.

    Out of core: one streamed pass over the file and one slice read; the folder is written
    whole or not at all, and --force replaces only an earlier report.

    Examples:

    
      qcar-fast report g.parquet
      qcar-fast report big_sweep/ -o big_report --force
    """
    from qcar_fast import report as report_mod

    with user_errors():
        folder = report_mod.make_report(file, out, force)
    note(f"wrote {folder / report_mod.REPORT_NAME}")

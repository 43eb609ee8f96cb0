"""``capillab report RUN... [--out DIR] [--format html|pdf]``: one self-contained HTML page per
run (figures embedded as PNG, also written beside it as PNG and SVG), with the results and their
uncertainties, the settings, the instruments and the events; or one PDF per run."""
from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path

from .errors import ConfigError
from .quantity_text import format_value


def _table(rows: list[tuple], head: tuple) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>")
    return "\n".join(out + ["</table>"])


def _result_rows(result: dict, units: dict | None = None, prefix: str = "") -> list[tuple]:
    """(quantity, value +- std) of every result: a nested result's under its dotted key
    (``evaporation.rate``; its lists, a fitted law's model curve, are left to the figures),
    each record of a list of records (a run's failures, cycles) on its own row
    (``failures[1]``); budgets are their own section. Units by the key, a nested
    result's by its own name."""
    units = units if units is not None else (result.get("units") or {})
    rows = []
    for key, value in result.items():
        if key == "units" or key.endswith("_std") or key.endswith("_budget"):
            continue
        name = prefix + key
        std = result.get(f"{key}_std")
        if isinstance(value, list) and not (isinstance(std, list) and len(std) == len(value)):
            std = result.get(f"{key}_cycle_std", std)     # pull-off: each cycle's own std
        if isinstance(value, dict):
            rows += _result_rows(value, units, f"{name}.")
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            rows.append((name, format_value(value, units.get(key, ""),
                                            std if isinstance(std, (int, float)) else None)))
        elif isinstance(value, list) and value and all(isinstance(x, (int, float)) or x is None for x in value):
            if prefix:                   # a nested result's curves (a law's model heights) are figure data
                continue
            # a list's stds beside it, point by point, when the results hold them
            stds = std if isinstance(std, list) and len(std) == len(value) else [None] * len(value)
            stds = [s if isinstance(s, (int, float)) and not isinstance(s, bool) else None for s in stds]
            rows.append((name, ", ".join(format_value(x, units.get(key, ""), s)
                                         for x, s in zip(value[:20], stds[:20]))
                         + (" ..." if len(value) > 20 else "")))
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            rows += [(f"{name}[{i}]", _record_text(item, units)) for i, item in enumerate(value[:20], 1)]
            if len(value) > 20:
                rows.append((f"{name}[21...]", f"{len(value) - 20} more"))
        elif isinstance(value, str):
            rows.append((name, value))
        elif isinstance(value, list) and value and all(isinstance(x, str) for x in value):
            rows.append((name, "; ".join(value)))      # the flags, the inputs per cycle
    return rows


def _record_text(item: dict, units: dict) -> str:
    """One record of a list of records as 'key = value +- std unit; ...' (its numbers and text)."""
    parts = []
    for k, v in item.items():
        if k.endswith("_std"):
            continue
        std = item.get(f"{k}_std")
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            parts.append(f"{k} = {format_value(v, units.get(k, ''), std if isinstance(std, (int, float)) else None)}")
        elif isinstance(v, str):
            parts.append(f"{k} = {v}")
    return "; ".join(parts)


BUDGET_HEAD = ("component", "type", "value", "std", "sensitivity", "contribution", "%", "source")


def budget_sections(result: dict) -> list[tuple[str, list[tuple], str]]:
    """The uncertainty budget of each result that has one (GUM, JCGM 100:2008), largest
    component first: (title "result = value +- std unit", rows (BUDGET_HEAD), advice)."""
    from capillab.analysis.budget import budgets_of

    out = []
    for b in budgets_of(result):
        v, s, unit = b["value"], b["std"], b["unit"]
        title = b["result"] + (" = " + format_value(v, unit, s if isinstance(s, (int, float)) else None)
                               if isinstance(v, (int, float)) else "")
        rows = [(c.get("name", ""), c.get("type", ""), f"{c.get('value', math.nan):.6g}",
                 f"{c.get('std', math.nan):.3g}",
                 f"{c.get('sensitivity', math.nan):.3g}", format_value(c.get("contribution", math.nan), unit),
                 f"{c.get('percent', math.nan):.1f}", c.get("source", "")) for c in b["components"]]
        out.append((title, rows, b["advice"]))
    return out


def _budget_html(result: dict) -> list[str]:
    sections = budget_sections(result)
    if not sections:
        return []
    parts = ["<h2>Uncertainty budgets</h2>",
             "<p>Each result's standard uncertainty from its components (GUM, JCGM 100:2008): "
             "type A from the scatter, type B from tolerances, calibrations and sampling limits; "
             "contribution = |sensitivity| x std, in the result's units; % of the combined variance.</p>"]
    for title, rows, advice in sections:
        parts += [f"<h3>{html.escape(title)}</h3>", _table(rows, BUDGET_HEAD)]
        if advice:
            parts.append(f"<p>{html.escape(advice)}</p>")
    return parts


def report_tables(run, result: dict) -> list[tuple[str, tuple, list[tuple]]]:
    """The report's tables, (title, head, rows), the same in the HTML page and the PDF: the
    run's identity, the results with their uncertainties, the uncertainty budgets (one row per
    component, the result named on its first), the settings, the sample, the instruments and
    the events."""
    from capillab.analysis.tables import analysis_identity

    settings = run.meta("settings", {}) or {}
    sample = run.meta("sample", {}) or {}
    ids = run.meta("instruments", {}) or {}
    analysis = analysis_identity(run) if run.results is not None else {}
    changed = analysis.get("analysis_changed") or {}
    budgets = [(title if i == 0 else "", *row) for title, rows, _advice in budget_sections(result)
               for i, row in enumerate(rows)]
    events = [(f"{e.time:.4f}", e.kind, e.cycle + 1 if e.cycle >= 0 else "", e.detail,
               "" if not math.isfinite(e.value) else format_value(e.value, e.units)) for e in run.events]
    run_rows = [(k, str(run.attrs.get(k, ""))) for k in RUN_KEYS]
    if analysis:
        run_rows.append(("analysis", f"version {analysis['analysis_version']} of {analysis['analysis_versions']} "
                                     f"({analysis.get('analysis_created') or ''})"
                         + "".join(f"; {k} {old} -> {new}" for k, (old, new) in changed.items())))
    return [
        ("Run", ("", ""), run_rows),
        ("Results", ("quantity", "value"), _result_rows(result)),
        ("Uncertainty budgets", ("result", *BUDGET_HEAD), budgets),
        ("Settings", ("setting", "value"), _used(settings, changed, "settings")),
        ("Sample", ("key", "value"), _used(sample, changed, "sample")),
        ("Instruments", ("instrument", "identity"),
         [(n, json.dumps(i, default=str)) for n, i in ids.items()]),
        ("Events", ("t (s)", "kind", "cycle", "detail", "value"), events)]


def _used(table: dict, changed: dict, kind: str) -> list[tuple]:
    """A recorded table's rows, each value the results used: a reanalysis's own value beside
    the recorded one ("20 (recorded 30)"), so the table matches the results shown."""
    rows = []
    for k, v in sorted(table.items()):
        old_new = changed.get(f"{kind}.{k}")
        rows.append((k, f"{old_new[1]} (recorded {v})" if old_new else str(v)))
    rows += [(k.split(".", 1)[1], f"{new} (recorded: none)") for k, (_old, new) in sorted(changed.items())
             if k.startswith(f"{kind}.") and k.split(".", 1)[1] not in table]
    return rows


RUN_KEYS = ("uid", "status", "reason", "start_time", "end_time", "operator", "capillab_version")


def _pages_of(rows: list[tuple], budget: int) -> list[list[tuple]]:
    """Rows grouped into pages of at most ``budget`` text lines (a row takes its tallest cell's)."""
    pages, page, used = [], [], 0
    for r in rows:
        n = max(1, *(str(c).count("\n") + 1 for c in r))
        if page and used + n > budget:
            pages.append(page)
            page, used = [], 0
        page.append(r)
        used += n
    return pages + [page] if page else pages


def _table_pages(title: str, rows: list[tuple], head: tuple):
    """One of the report's tables as PDF pages (matplotlib tables, A4: portrait, landscape
    for a table of more than five columns). Long cells wrap, none is cut: every row of the
    HTML table is here whole, the pages as many as it takes."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    wide = len(head) > 5
    width = 40 if wide else 70
    rows = [tuple("\n".join(textwrap.wrap(str(c), width)) for c in r) for r in rows] \
        or [("(none)",) + ("",) * (len(head) - 1)]
    size = (11.69, 8.27) if wide else (8.27, 11.69)
    line = 0.0135 * 11.69 / size[1]          # one text line of 7 pt, as a fraction of the axes
    pages = _pages_of(rows, int(0.95 / line) - 2)
    for i, chunk in enumerate(pages):
        fig = plt.figure(figsize=size)
        ax = fig.add_axes((0.04, 0.03, 0.92, 0.9))
        ax.axis("off")
        t = ax.table(cellText=chunk, colLabels=list(head), loc="upper left", cellLoc="left",
                     colLoc="left")
        t.auto_set_font_size(False)
        t.set_fontsize(7)
        t.auto_set_column_width(list(range(len(head))))
        for (r, _c), cell in t.get_celld().items():
            n = 1 if r == 0 else max(1, *(str(c).count("\n") + 1 for c in chunk[r - 1]))
            cell.set_height(line * (n + 0.6))
        fig.suptitle(title + (f" ({i + 1} of {len(pages)})" if len(pages) > 1 else ""), fontsize=10)
        yield fig


def _analysis_of(run) -> dict:
    """The run's recorded results, else its analysis now; a failing analysis is reported, the
    run's data still shown."""
    import capillab.protocols as protocols

    if run.results is not None:
        return run.results
    try:
        return protocols.load(run.protocol).analyze(run)
    except Exception as exc:   # a report of a run whose analysis fails still shows its data
        return {"analysis_error": f"{type(exc).__name__}: {exc}"}


def _figures_of(run, result: dict) -> dict:
    """The run's figures, its protocol's headline first (protocols/views.py)."""
    import capillab.protocols as protocols
    from capillab.analysis.figures import figures_for

    try:
        views = protocols.load(run.protocol).VIEWS
    except KeyError:
        views = protocols.Views()
    return figures_for(run, result, views.nexus_plot, views.figures, views.model_curve, views.headline)


def _tight_bbox(fig):
    """The figure's tight bounding box (inches, padded by ``savefig.pad_inches``), laid out once
    for every file written from it: ``savefig(bbox_inches="tight")`` lays the whole figure out
    again, ticks and text, before each file it writes."""
    from matplotlib import rcParams

    fig.draw_without_rendering()
    pad = rcParams["savefig.pad_inches"]
    return fig.get_tightbbox().padded(pad, pad)


def _write_pdf(target: Path, heading: str, figs: dict, tables) -> None:
    from matplotlib.backends.backend_pdf import PdfPages

    with PdfPages(target) as pdf:
        for fig in figs.values():
            pdf.savefig(fig)
        for title, head, rows in tables:
            for fig in _table_pages(f"{heading}: {title}", rows, head):
                pdf.savefig(fig)
                fig.clf()


def _write_html(target: Path, stem: str, heading: str, figs: dict, tables, result: dict) -> None:
    """The page: the run and results tables, the budgets, the figures (embedded PNG, also
    written beside it as PNG and SVG), then the other tables."""
    by_title = {title: (head, rows) for title, head, rows in tables}
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(stem)}</title>",
             "<style>body{font-family:sans-serif;max-width:60em;margin:auto}"
             "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px;text-align:left}"
             "</style></head><body>", f"<h1>{html.escape(heading)}</h1>",
             _table(by_title["Run"][1], by_title["Run"][0]),
             "<h2>Results</h2>", _table(by_title["Results"][1], by_title["Results"][0])]
    parts += _budget_html(result)
    parts.append("<h2>Figures</h2>")
    for name, fig in figs.items():
        # one layout and one raster per figure: the embedded PNG is the file beside the page
        bbox = _tight_bbox(fig)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", bbox_inches=bbox)
        png = buf.getvalue()
        (target.parent / f"{stem}.{name}.png").write_bytes(png)
        fig.savefig(target.parent / f"{stem}.{name}.svg", bbox_inches=bbox)
        data = base64.b64encode(png).decode()
        parts.append(f"<figure><img alt='{name}' src='data:image/png;base64,{data}'>"
                     f"<figcaption>{html.escape(name)}</figcaption></figure>")
    for title in ("Settings", "Sample", "Instruments", "Events"):
        head, rows = by_title[title]
        parts += [f"<h2>{title}</h2>", _table(rows, head)]
    parts.append("</body></html>")
    target.write_text("\n".join(parts))


def write_report(path: str | Path, out_dir: str | Path, fmt: str = "html") -> Path:
    """The report of the run file ``path`` in ``out_dir``: ``STEM.html`` (self-contained,
    figures beside it) or ``STEM.pdf`` (the figures, then the same tables as the HTML)."""
    from .runfile_cli import _open_run

    if fmt not in ("html", "pdf"):
        raise ConfigError(f"--format: html or pdf, got {fmt!r}")
    run = _open_run(path)
    result = _analysis_of(run)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = Path(path).stem
    heading = f"{run.protocol} run {stem}"
    figs = _figures_of(run, result)
    tables = report_tables(run, result)
    target = out / f"{stem}.{fmt}"
    try:
        if fmt == "pdf":
            _write_pdf(target, heading, figs, tables)
        else:
            _write_html(target, stem, heading, figs, tables, result)
    finally:
        import matplotlib.pyplot as plt

        plt.close("all")
    return target

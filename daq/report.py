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


def _result_rows(result: dict) -> list[tuple]:
    units = result.get("units") or {}
    rows = []
    for key, value in result.items():
        if key == "units" or key.endswith("_std"):
            continue
        std = result.get(f"{key}_std")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            rows.append((key, format_value(value, units.get(key, ""),
                                           std if isinstance(std, (int, float)) else None)))
        elif isinstance(value, list) and value and all(isinstance(x, (int, float)) or x is None for x in value):
            rows.append((key, ", ".join(format_value(x, units.get(key, "")) for x in value[:20])
                         + (" ..." if len(value) > 20 else "")))
        elif isinstance(value, str):
            rows.append((key, value))
    return rows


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
        rows = [(c.get("name", ""), c.get("type", ""), f"{c.get('value', math.nan):.6g}", f"{c.get('std', math.nan):.3g}",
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


def _table_pages(title: str, rows: list[tuple], head: tuple, per_page: int = 34):
    """The HTML report's tables as PDF pages (matplotlib tables, A4 portrait)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [tuple(str(c)[:90] for c in r) for r in rows] or [("(none)",) + ("",) * (len(head) - 1)]
    for start in range(0, len(rows), per_page):
        fig = plt.figure(figsize=(8.27, 11.69))
        ax = fig.add_axes((0.05, 0.05, 0.9, 0.88))
        ax.axis("off")
        chunk = rows[start:start + per_page]
        t = ax.table(cellText=chunk, colLabels=list(head), loc="upper left", cellLoc="left",
                     colLoc="left")
        t.auto_set_font_size(False)
        t.set_fontsize(7)
        t.auto_set_column_width(list(range(len(head))))
        fig.suptitle(title + (f" ({start // per_page + 1})" if len(rows) > per_page else ""), fontsize=10)
        yield fig


def write_report(path: str | Path, out_dir: str | Path, fmt: str = "html") -> Path:
    from capillab import protocols
    from capillab.analysis.figures import figures_for

    from .runfile_cli import _open_run

    run = _open_run(path)
    result = run.results
    if result is None:
        try:
            result = protocols.load(run.protocol).analyze(run)
        except Exception as exc:   # a report of a run whose analysis fails still shows its data
            result = {"analysis_error": f"{type(exc).__name__}: {exc}"}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = Path(path).stem
    try:
        views = protocols.load(run.protocol).VIEWS
    except KeyError:
        views = protocols.Views()
    figs = figures_for(run, result, views.nexus_plot, views.figures)
    if fmt == "pdf":
        from matplotlib.backends.backend_pdf import PdfPages

        target = out / f"{stem}.pdf"
        settings = run.meta("settings", {}) or {}
        sample = run.meta("sample", {}) or {}
        with PdfPages(target) as pdf:
            for fig in figs.values():
                pdf.savefig(fig)
            for title, rows, head in (
                    ("Run", [(k, str(run.attrs.get(k, ""))) for k in (
                        "uid", "status", "reason", "start_time", "end_time", "operator",
                        "capillab_version")], ("", "")),
                    ("Results", _result_rows(result), ("quantity", "value")),
                    ("Uncertainty budgets",
                     [(title if i == 0 else "", row[0], row[1], row[5], row[6], row[7])
                      for title, lines, _ in budget_sections(result) for i, row in enumerate(lines)],
                     ("result", "component", "type", "contribution", "%", "source")),
                    ("Settings", sorted((k, str(v)) for k, v in settings.items()), ("setting", "value")),
                    ("Sample", sorted((k, str(v)) for k, v in sample.items()), ("key", "value"))):
                for fig in _table_pages(f"{run.protocol} run {stem}: {title}", rows, head):
                    pdf.savefig(fig)
        import matplotlib.pyplot as plt

        plt.close("all")
        return target
    if fmt != "html":
        raise ConfigError(f"--format: html or pdf, got {fmt!r}")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(stem)}</title>",
             "<style>body{font-family:sans-serif;max-width:60em;margin:auto}"
             "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px;text-align:left}"
             "</style></head><body>",
             f"<h1>{html.escape(run.protocol)} run {html.escape(stem)}</h1>",
             _table([(k, run.attrs.get(k, "")) for k in ("status", "reason", "start_time", "end_time",
                                                         "operator", "capillab_version")], ("", "")),
             "<h2>Results</h2>", _table(_result_rows(result), ("quantity", "value"))]
    parts += _budget_html(result)
    parts.append("<h2>Figures</h2>")
    for name, fig in figs.items():
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        fig.savefig(out / f"{stem}.{name}.png")
        fig.savefig(out / f"{stem}.{name}.svg")
        data = base64.b64encode(buf.getvalue()).decode()
        parts.append(f"<figure><img alt='{name}' src='data:image/png;base64,{data}'>"
                     f"<figcaption>{html.escape(name)}</figcaption></figure>")
    settings = run.meta("settings", {}) or {}
    parts += ["<h2>Settings</h2>", _table(sorted(settings.items()), ("setting", "value"))]
    sample = run.meta("sample", {}) or {}
    parts += ["<h2>Sample</h2>", _table(sorted(sample.items()), ("key", "value"))]
    ids = run.meta("instruments", {}) or {}
    parts += ["<h2>Instruments</h2>",
              _table([(n, json.dumps(i, default=str)) for n, i in ids.items()], ("instrument", "identity"))]
    parts += ["<h2>Events</h2>",
              _table([(f"{e.time:.4f}", e.kind, e.cycle + 1 if e.cycle >= 0 else "", e.detail,
                       "" if not math.isfinite(e.value) else format_value(e.value, e.units))
                      for e in run.events],
                     ("t (s)", "kind", "cycle", "detail", "value"))]
    parts.append("</body></html>")
    target = out / f"{stem}.html"
    target.write_text("\n".join(parts))
    import matplotlib.pyplot as plt

    plt.close("all")
    return target

"""The self-contained HTML report of ``kneesea reproduce``: figures, and the paper beside kneesea.

:func:`render_report` turns result records, figures (already encoded as ``data:`` URIs) and
text sections into one HTML file with no external resources: it can be mailed, archived or
opened offline. The table has one row per number of the paper; numbers obtained for both loop
variants sit side by side, each with its relative difference to the paper.

Examples
--------
>>> from kneesea.experiments.records import ResultRecord
>>> rec = ResultRecord("torque_bandwidth.spring3.as_built", "torque bandwidth", "Hz", 9.6, 8.9,
...                    "")
>>> html = render_report([rec], [], [], title="t")
>>> "<table" in html and "8.9" in html and "−7 %" in html
True
"""

from __future__ import annotations

import html
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from kneesea.app.report_limits import Limit
from kneesea.experiments.records import ResultRecord
from kneesea.experiments.registry import RESULTS, LoopVariant

__all__ = [
    "ReportFigure",
    "ReportSection",
    "TableRow",
    "render_report",
    "table_rows",
    "write_report",
]


DEFAULT_TITLE = "kneesea — reproduction of dos Santos, Caurin & Siqueira (2015)"


@dataclass(frozen=True)
class ReportFigure:
    """One figure of the report.

    Attributes
    ----------
    key
        Anchor name (e.g. ``fig14``).
    title
        Caption heading, e.g. "Fig. 14 — torque-control frequency response".
    caption
        What it shows and how it was obtained.
    data_uri
        ``data:image/png;base64,...`` or ``data:image/svg+xml;base64,...``.
    """

    key: str
    title: str
    caption: str
    data_uri: str


@dataclass(frozen=True)
class ReportSection:
    """A titled block: paragraphs, a bullet list and a table (plain strings, escaped on output).

    Attributes
    ----------
    title
        Heading.
    paragraphs
        Text paragraphs.
    items
        Bullet points.
    table
        Rows of cells; the first row is the header.
    """

    title: str
    paragraphs: tuple[str, ...]
    items: tuple[str, ...] = field(default=())
    table: tuple[tuple[str, ...], ...] = field(default=())


@dataclass(frozen=True)
class TableRow:
    """One row of the comparison table: a base id and its value(s)."""

    base_id: str
    quantity: str
    unit: str
    paper: float | None
    source: str
    single: ResultRecord | None
    by_variant: dict[LoopVariant, ResultRecord]
    paper_note: str


def _variant_of(record_id: str) -> tuple[str, LoopVariant | None]:
    for v in LoopVariant:
        sfx = "." + v.value
        if record_id.endswith(sfx):
            return record_id[: -len(sfx)], v
    return record_id, None


def table_rows(records: Sequence[ResultRecord]) -> list[TableRow]:
    """Group records by base id (registry order first, then any others)."""
    notes = {s.id: s.paper_note for s in RESULTS}
    order: dict[str, int] = {}
    for i, s in enumerate(RESULTS):
        order.setdefault(_variant_of(s.id)[0], i)
    rows: dict[str, TableRow] = {}
    for r in records:
        base, v = _variant_of(r.id)
        row = rows.get(base)
        if row is None:
            row = TableRow(
                base, r.quantity, r.unit, r.paper, r.source, None, {}, notes.get(r.id, "")
            )
            rows[base] = row
        if v is None:
            rows[base] = TableRow(
                base, r.quantity, r.unit, r.paper, r.source, r, row.by_variant, row.paper_note
            )
        else:
            row.by_variant[v] = r
    return sorted(rows.values(), key=lambda row: order.get(row.base_id, len(order)))


def paper_precision(paper: float) -> tuple[int, int]:
    """(decimal places, significant digits) of the paper's printed number.

    >>> paper_precision(9.6), paper_precision(0.0044), paper_precision(82.0), paper_precision(3.0)
    ((1, 2), (4, 2), (0, 2), (0, 1))
    """
    text = f"{abs(paper):.12g}"
    if "e" in text:  # pragma: no cover - the paper prints no such number
        return 3, 3
    decimals = len(text.partition(".")[2])
    return decimals, max(1, len(text.replace(".", "").lstrip("0")))


def format_value(x: float | None, paper: float | None) -> str:
    """``x`` printed to the paper's precision: its decimal places, and at least its significant
    digits (a value much smaller than the paper's keeps that many); 3 digits where the paper
    prints no number.

    >>> format_value(6.6084, 9.6), format_value(12.34, 9.6), format_value(0.534, 9.6)
    ('6.6', '12.3', '0.53')
    >>> format_value(103.4, 82.0), format_value(0.1052, 0.137), format_value(-0.99, 3.0)
    ('103', '0.105', '−1.0')
    >>> format_value(None, 1.0), format_value(0.01234, None)
    ('—', '0.0123')
    """
    if x is None or not math.isfinite(x):
        return "—"
    if paper is None or paper == 0 or not math.isfinite(paper):
        return f"{x:.3g}".replace("-", "−")
    decimals, sig = paper_precision(paper)
    if x != 0:
        decimals = max(decimals, sig - 1 - math.floor(math.log10(abs(x))))
    s = f"{x:.{decimals}f}"
    if float(s) == 0:
        s = s.lstrip("-")
    return s.replace("-", "−")


# --- issue 13: the confidence interval beside each identified number -----------------------


def _interval(r: ResultRecord | None) -> str:
    """``<br>`` and the record's confidence interval (or "not determined"), or ""."""
    if r is None or r.identification is None:
        return ""
    ident = r.identification
    if not ident.determined:
        return '<br><span class="note" title="' + html.escape(ident.reason) + '">n.d.</span>'
    lo, hi = ident.interval
    if not math.isfinite(lo):
        return ""
    title = html.escape(ident.describe())
    return f'<br><span class="note" title="{title}">{format_interval(lo, hi, r.paper)}</span>'


def format_interval(lo: float, hi: float, paper: float | None) -> str:
    """``[lo, hi]`` to the paper's precision, with up to two more digits where the ends would
    print alike.

    >>> format_interval(2.77, 3.10, 3.0), format_interval(5.83, 6.61, 6.8)
    ('[2.8, 3.1]', '[5.8, 6.6]')
    >>> format_interval(0.5, math.inf, 0.4)
    '[0.5, ∞]'
    """
    p = interval_precision(lo, hi, paper)
    return f"[{format_value(lo, p)}, {'∞' if hi == math.inf else format_value(hi, p)}]"


def interval_precision(lo: float, hi: float, paper: float | None) -> float | None:
    """The precision (a "paper value", as :func:`format_value` takes it) ``[lo, hi]`` prints
    at: the paper's, or up to two digits finer where its ends would print alike. The value
    inside the interval is printed at the same precision, so that it never prints outside.

    >>> interval_precision(2.77, 3.10, 3.0), interval_precision(5.83, 6.61, 6.8)
    (0.3, 6.8)
    """
    if paper is None or hi == math.inf:
        return paper
    p = paper
    for extra in range(3):
        p = paper / 10.0**extra
        if format_value(lo, p) != format_value(hi, p):
            break
    return p


def _value(r: ResultRecord | None) -> str:
    """The value to the paper's precision (to its interval's, when that is finer), its full
    precision in the tooltip."""
    if r is None or r.kneesea is None:
        return "—"
    p = r.paper
    ident = r.identification
    if ident is not None and ident.determined and math.isfinite(ident.interval[0]):
        p = interval_precision(ident.interval[0], ident.interval[1], r.paper)
    return f'<span title="{r.kneesea:.6g}">{format_value(r.kneesea, p)}</span>'


def _limits_html(factors: Sequence[Limit]) -> str:
    """The measures that limit a number: binding ones in bold, each with its meaning."""
    parts = []
    for f in factors:
        t = html.escape(f.text())
        tip = html.escape(f.describe())
        parts.append(
            f'<b title="{tip}">{t}</b>' if f.binding else f'<span title="{tip}">{t}</span>'
        )
    return ", ".join(parts)


_SENTENCE_END = re.compile(
    r"(?<=[a-z%)])(?<!Fig)(?<!Figs)(?<!eq)(?<!Eq)(?<!e\.g)(?<!i\.e)\. (?=[A-Z0-9(])"
)


def _first_sentence(text: str, limit: int = 48) -> str:
    head = _SENTENCE_END.split(text, maxsplit=1)[0].rstrip(".")
    if len(head) > limit:
        head = head[:limit].rsplit(" ", 1)[0] + " …"
    return head


def _folded(summary: Sequence[str], parts: Sequence[str]) -> str:
    """Explanations folded behind their first sentences (HTML ``<details>``), so the table
    reads at a glance; the full text on a click.

    >>> _folded(["as built: Within 2 % of the paper. 95 % interval"], ["full"])
    '<details><summary>as built: Within 2 % of the paper</summary>full</details>'
    """
    if not parts:
        return ""
    head = " · ".join(_first_sentence(t) for t in summary if t) or "the paper's note"
    return f"<details><summary>{html.escape(head)}</summary>{'<br>'.join(parts)}</details>"


def _rel(r: ResultRecord | None) -> str:
    if r is None or r.relative_difference is None:
        return ""
    pct = 100.0 * r.relative_difference
    txt = f"{pct:+.0f} %".replace("-", "−")
    if txt in ("+0 %", "−0 %"):
        txt = "0 %"
    cls = "good" if abs(pct) <= 25 else ("fair" if abs(pct) <= 50 else "bad")
    return f'<span class="{cls}">{html.escape(txt)}</span>'


_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1400px;margin:2em auto;
padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em}h2{margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:.86em;width:100%}
th,td{border:1px solid #ddd;padding:3px 6px;vertical-align:top}
th{background:#f3f3f3;position:sticky;top:0}
td.num{text-align:right;white-space:nowrap;font-variant-numeric:tabular-nums}
td.id{font-family:ui-monospace,monospace;font-size:.85em;width:11em;max-width:11em}
.good{color:#176117}.fair{color:#8a6100}.bad{color:#a11}
figure{margin:1.5em 0;page-break-inside:avoid}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.9em;color:#444}.note{color:#666;font-size:.9em}
code{background:#f5f5f5;padding:0 3px}
td.lim{font-size:.9em;color:#666;min-width:13em}td.expl{min-width:18em}td.lim span,td.lim b{white-space:nowrap}td.lim b{color:#222}
details summary{cursor:pointer;color:#444}details[open] summary{color:#222}
"""


_SHORT = {LoopVariant.AS_DESIGNED: "designed", LoopVariant.AS_BUILT: "built"}


def _table_html(rows: Sequence[TableRow], limits: Mapping[str, Sequence[Limit]]) -> str:
    head = (
        "<tr><th>id</th><th>quantity</th><th>unit</th><th>paper</th>"
        "<th>kneesea<br>as designed</th><th>Δ</th><th>kneesea<br>as built</th><th>Δ</th>"
        "<th>what limits it</th><th>explanation</th></tr>"
    )
    body: list[str] = []
    for row in rows:
        cells = [
            f'<td class="id">{html.escape(row.base_id).replace(".", ".<wbr>")}</td>',  # breaks at the dots
            f"<td>{html.escape(row.quantity)}"
            + (f'<br><span class="note">{html.escape(row.source)}</span>' if row.source else "")
            + "</td>",
            f"<td>{html.escape(row.unit)}</td>",
            f'<td class="num">{format_value(row.paper, row.paper)}</td>',
        ]
        explanations: list[str] = []
        summary: list[str] = []
        limit_cells: list[str] = []
        if row.paper_note:
            explanations.append(f'<span class="note">Paper: {html.escape(row.paper_note)}</span>')
        if row.single is not None:
            r = row.single
            cells.append(f'<td class="num" colspan="3">{_value(r)}{_interval(r)}</td>')
            cells.append(f'<td class="num">{_rel(r)}</td>')
            limit_cells.append(_limits_html(limits.get(r.id, ())))
            if r.explanation:
                explanations.append(html.escape(r.explanation))
                summary.append(r.explanation)
        else:
            for v in (LoopVariant.AS_DESIGNED, LoopVariant.AS_BUILT):
                rv = row.by_variant.get(v)
                cells.append(f'<td class="num">{_value(rv)}{_interval(rv)}</td>')
                cells.append(f'<td class="num">{_rel(rv)}</td>')
                if rv is not None and limits.get(rv.id):
                    limit_cells.append(f"<i>{_SHORT[v]}:</i> {_limits_html(limits[rv.id])}")
                if rv is not None and rv.explanation:
                    explanations.append(
                        f"<b>{html.escape(v.label)}:</b> {html.escape(rv.explanation)}"
                    )
                    summary.append(f"{_SHORT[v]}: {rv.explanation}")
        cells.append('<td class="lim">' + "<br>".join(c for c in limit_cells if c) + "</td>")
        cells.append('<td class="expl">' + _folded(summary, explanations) + "</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table>\n<thead>{head}</thead>\n<tbody>\n" + "\n".join(body) + "\n</tbody></table>"


def _section_html(s: ReportSection) -> str:
    parts = [f"<h2>{html.escape(s.title)}</h2>"]
    parts += [f"<p>{html.escape(p)}</p>" for p in s.paragraphs]
    if s.items:
        parts.append("<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in s.items) + "</ul>")
    if s.table:
        head, *rows = s.table
        parts.append(
            "<table><thead><tr>"
            + "".join(f"<th>{html.escape(c)}</th>" for c in head)
            + "</tr></thead><tbody>"
            + "".join(
                "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                for row in rows
            )
            + "</tbody></table>"
        )
    return "\n".join(parts)


def _paper_table(
    records: Sequence[ResultRecord], limits: Mapping[str, Sequence[Limit]] | None
) -> str:
    """The table of the paper's numbers (omitted from a report without records, e.g. the
    controller comparison's)."""
    return (
        "<h2>The paper's numbers beside kneesea's</h2>\n"
        '<p class="note">Δ = (kneesea − paper)/paper; green within 25 %, amber within 50 %. '
        "Values for both loop variants where the experiment runs through the torque loop. "
        "[low, high] under a number read off an identified frequency response: its 95 % "
        "confidence interval from the coherence and the number of averages (estimator settings "
        "in its tooltip and in results.json); n.d.: not determined (the reason is in the "
        "explanation). Numbers are printed to the paper's precision (the full value in the "
        "tooltip). What limits it: measures computed from the run that produced the number — "
        "the fraction of time at the drive's current limit, the coherence where it was read, "
        "the FRF bin over the number, the number over the Nyquist frequency and over the top of "
        "the excited band, the encoder step; bold where binding (thresholds in the tooltips). "
        "Click an explanation to unfold it.</p>\n"
        f"{_table_html(table_rows(records), limits or {})}\n"
    )


def render_report(
    records: Sequence[ResultRecord],
    figures: Sequence[ReportFigure],
    sections: Sequence[ReportSection],
    *,
    title: str = DEFAULT_TITLE,
    preamble: Sequence[str] = (),
    footer: str = "",
    limits: Mapping[str, Sequence[Limit]] | None = None,
) -> str:
    """The report as one HTML string (no external resources).

    Parameters
    ----------
    records
        Every result record (both variants where there are two).
    figures
        Figures in display order.
    sections
        Text sections placed between the table and the figures (method, findings, …).
    preamble
        Paragraphs under the title (e.g. the variant verdict).
    footer
        A last line (e.g. versions and the command that produced it).
    limits
        Record id → what limits the number
        (:func:`kneesea.app.report_limits.limiting_factors`); none shown if omitted.
    """
    toc = "".join(
        f'<li><a href="#{html.escape(f.key)}">{html.escape(f.title)}</a></li>' for f in figures
    )
    figs = "\n".join(
        f'<figure id="{html.escape(f.key)}"><img alt="{html.escape(f.title)}" '
        f'src="{f.data_uri}"><figcaption><b>{html.escape(f.title)}.</b> '
        f"{html.escape(f.caption)}</figcaption></figure>"
        for f in figures
    )
    pre = "\n".join(f"<p>{html.escape(p)}</p>" for p in preamble)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
        f"<h1>{html.escape(title)}</h1>\n{pre}\n"
        + (_paper_table(records, limits) if records else "")
        + "\n".join(_section_html(s) for s in sections)
        + (f"\n<h2>Figures</h2>\n<ul>{toc}</ul>\n{figs}\n" if figures else "")
        + (f'<p class="note">{html.escape(footer)}</p>' if footer else "")
        + "\n</body></html>\n"
    )


def write_report(
    path: Path,
    records: Sequence[ResultRecord],
    figures: Sequence[ReportFigure],
    sections: Sequence[ReportSection],
    *,
    title: str = DEFAULT_TITLE,
    preamble: Sequence[str] = (),
    footer: str = "",
    limits: Mapping[str, Sequence[Limit]] | None = None,
) -> Path:
    """:func:`render_report` written to ``path`` (UTF-8, atomically)."""
    from kneesea.model.files import write_text_atomic

    text = render_report(
        records, figures, sections, title=title, preamble=preamble, footer=footer, limits=limits
    )
    return write_text_atomic(path, text, what="HTML report")

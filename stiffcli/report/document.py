"""report.html and report.md of ``stiffcli compare``: one document, built once as sections of
blocks (paragraphs, tables, lists, code, pictures) and rendered twice.

The document reads from the top: a table of contents, the aggregate per estimator across the logs
(ranked, the best value of each column marked, the baseline as the reference), the metrics per log,
force tracking, the pictures, notes, the configuration (shared once, then each log's differences)
and the versions. Its text grows with the logs and the estimators, not with episodes or samples;
every heading is unique, and every metric column links to its definition in the docs
(``METRIC_DOCS#metric-<column>``).
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli.analysis.metrics import METRIC_ANCHORS
from stiffcli.analysis.percent import format_pct
from stiffcli.app.compare import Comparison
from stiffcli.config import dump_toml
from stiffcli.estimators.registry import PARAMETER_TABLES, spec

__all__ = ["METRIC_DOCS", "episode_summary", "render_html", "render_markdown", "report_document"]

# where the metrics are defined: the docs file in stiffcli's repository, one anchor per column
METRIC_DOCS = "docs/baselines.md"

# every metric column the report shows: (column, header, short definition); the one table
PER_LOG_COLUMNS: tuple[tuple[str, str, str], ...] = (
    (
        "time_to_band_from_contact_s",
        "time to ±5 % after contact onset [s]",
        "from the start of the first contact until the estimate enters ±5 % of the truth and stays "
        "(estimate's summary gives the same number)",
    ),
    (
        "steady_state_error_pct",
        "steady-state error",
        "|median estimate / truth − 1| over the last 20 % of each contact, averaged",
    ),
    ("rmse", "RMSE [N/m]", "over contact samples where the truth is known"),
    (
        "median_relative_error_pct",
        "median rel. error",
        "median of |estimate − truth| / truth over the same samples",
    ),
    (
        "episodes",
        "contact episodes",
        "contact: |force − free-space force| above [contact] enter, 0.5 N by default, with hysteresis",
    ),
    (
        "consistency_ratio",
        "consistency of episode medians (max/min)",
        "largest over smallest episode median: 1 means every contact agrees (read it on one object)",
    ),
    (
        "consistency_vs_truth_ratio",
        "consistency against the truth (max/min)",
        "largest over smallest (median estimate / truth) over the last 20 % of each contact: 1 means every "
        "contact is off the truth by the same factor, even where the object changes",
    ),
    (
        "free_space_false_pct",
        "false estimates in free space",
        "share of samples outside contact where the estimator gives a value of its own above 50 N/m in magnitude",
    ),
    (
        "free_space_held_pct",
        "held in free space",
        "share of samples outside contact where it holds a value above 50 N/m from before (its starting "
        "value, or the last contact's estimate): not a free-space estimate, not counted as false",
    ),
    (
        "episode_medians",
        "episode medians [N/m]",
        "median estimate in each contact episode; with several their median (IQR, range), each in metrics.csv",
    ),
)
AGGREGATE_HEADERS: tuple[tuple[str, str, str], ...] = (
    ("n_logs", "logs", "logs the estimator ran on (of them judged against the truth; missed: no estimate there)"),
    ("rel_error_median_pct", "median rel. error", "of the per-log median relative error in contact, over the logs"),
    ("rel_error_mean_pct", "mean", "likewise"),
    ("rel_error_rmse_pct", "rmse", "likewise: root mean square over the logs"),
    ("rel_error_std_pct", "std", "likewise: population standard deviation"),
    ("rel_error_min_pct", "min", "likewise"),
    ("rel_error_max_pct", "max", "likewise"),
    ("within_5pct_logs_pct", "logs within 5 %", "share of the judged logs whose relative error is at most 5 %"),
    (
        "time_to_band_median_s",
        "time to ±5 % after contact onset [s]",
        "median over the judged logs; a log never in the band counts as late",
    ),
    (
        "free_space_false_pct",
        "false estimates in free space",
        "mean over the logs of the share of false free-space estimates",
    ),
)
_RANK_NOTE = (
    "Ranked by the median relative error over the logs with the truth (a log without an estimate counts as the "
    "largest error), then by the share of logs within 5 %; the best value of each column is marked in bold. "
    "The baseline is the reference, not ranked. aggregate.csv has these rows."
)
_TRACKING_NOTE = (
    "RMS and largest difference between the measured force and the designed critically damped response "
    "to the input force (the force a matched K_sn would give); tracking.csv has the numbers."
)


def metric_link(column: str, *, aggregated: bool = False) -> str:
    """The link to the definition of a metric column in the docs: a per-log column's anchor from
    ``METRIC_ANCHORS``, an aggregate column's from its name."""
    anchor = None if aggregated else METRIC_ANCHORS.get(column)
    return f"{METRIC_DOCS}#{anchor or 'metric-' + column.replace('_', '-')}"


@dataclass(frozen=True)
class Cell:
    text: str
    href: str | None = None
    best: bool = False


@dataclass(frozen=True)
class Table:
    head: tuple[Cell, ...]
    body: tuple[tuple[Cell, ...], ...]


@dataclass(frozen=True)
class Para:
    parts: tuple[tuple[str, str | None], ...]  # (text, link or None)


@dataclass(frozen=True)
class Items:
    items: tuple[tuple[str, str, str | None], ...]  # (name in bold, text, link of the name)


@dataclass(frozen=True)
class Code:
    text: str


@dataclass(frozen=True)
class Picture:
    name: str
    alt: str


Block = Table | Para | Items | Code | Picture


@dataclass
class Section:
    title: str
    level: int = 2
    blocks: list[Block] = field(default_factory=list)
    ident: str = ""
    tile: bool = False  # shown side by side with its neighbours in report.html (the logs' pictures)


def _slug(title: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", title.lower()).strip().replace(" ", "-")


def episode_summary(medians: list[float | None] | None) -> str:
    """The episode medians [N/m] in a few numbers: the one median, or ``median (IQR q1–q3, range
    lo–hi)`` of several; "–" for none."""
    values = np.array([m for m in medians or [] if m is not None], dtype=float)
    if values.size == 0:
        return "–"
    if values.size == 1:
        return f"{values[0]:.4g}"
    q1, q2, q3 = np.percentile(values, [25, 50, 75])
    return f"{q2:.4g} (IQR {q1:.4g}–{q3:.4g}, range {values.min():.4g}–{values.max():.4g})"


def _fmt(value: Any) -> str:
    if value is None or value == "":
        return "–"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join("–" if v is None else f"{v:.4g}" for v in value)
    return str(value)


def _cell(row: dict[str, Any], key: str) -> str:
    if key == "episode_medians":  # joined by ";" for metrics.csv
        text = row.get(key) or ""
        return episode_summary([float(v) if v else None for v in text.split(";")] if text else [])
    value = row.get(key)
    if key.endswith("_pct") and not isinstance(value, str):
        return format_pct(value)
    return value if isinstance(value, str) else _fmt(value)


def _ran(comp: Comparison) -> list[str]:
    """The estimators that ran on at least one log, in the comparison's order."""
    return [name for name in comp.estimators if any(name in lc.metrics for lc in comp.logs)]


def _aggregate_section(comp: Comparison, aggregate: Sequence[dict[str, Any]]) -> Section:
    head = (
        Cell("rank"),
        Cell("estimator"),
        *(Cell(title, metric_link(col, aggregated=True)) for col, title, _ in AGGREGATE_HEADERS),
    )
    body = []
    for row in (r for r in aggregate if r["n_logs"]):  # estimators that ran somewhere
        reference = row["role"] == "reference"
        logs = f"{row['n_logs']} ({row['n_judged']} judged" + (
            f", {row['n_missed']} missed)" if row["n_missed"] else ")"
        )
        cells = [Cell(logs)] + [Cell(_cell(row, c), best=c in row["best"]) for c, _, _ in AGGREGATE_HEADERS[1:]]
        name = row["estimator"] + (" (baseline: reference)" if reference else "")
        body.append((Cell("–" if row["rank"] is None else str(row["rank"])), Cell(name), *cells))
    defs = tuple((title, text, metric_link(col, aggregated=True)) for col, title, text in AGGREGATE_HEADERS)
    return Section(
        "Aggregate per estimator", blocks=[Para(((_RANK_NOTE, None),)), Table(head, tuple(body)), Items(defs)]
    )


def _per_log_section(comp: Comparison, rows: list[dict[str, Any]]) -> Section:
    ran = set(_ran(comp))
    head = (Cell("log"), Cell("estimator"), *(Cell(title, metric_link(col)) for col, title, _ in PER_LOG_COLUMNS))
    body = []
    for r in rows:
        if r["estimator"] not in ran:
            continue
        if not r["available"]:
            rest = [Cell(f"not run: {r['reason']}"), *[Cell("")] * (len(PER_LOG_COLUMNS) - 1)]
        else:
            rest = [Cell(_cell(r, col)) for col, _, _ in PER_LOG_COLUMNS]
        name = r["estimator"] + (" (baseline)" if r["role"] == "baseline" else "")
        body.append((Cell(r["log"]), Cell(name), *rest))
    defs = tuple((title, text, metric_link(col)) for col, title, text in PER_LOG_COLUMNS)
    more = Para(
        (
            ("Every number per log and episode is in ", None),
            ("metrics.csv", "metrics.csv"),
            ("; each column is defined in ", None),
            (METRIC_DOCS, METRIC_DOCS),
            (" of stiffcli.", None),
        )
    )
    return Section("Metrics per log", blocks=[Table(head, tuple(body)), Items(defs), more])


def _tracking_section(comp: Comparison, pictures: set[str]) -> Section | None:
    tracked = [(lc.label, lc.tracking) for lc in comp.logs if lc.tracking is not None]
    if not tracked:
        return None
    head = tuple(
        Cell(h)
        for h in ("log", "K_sn adapted by", "retunes", "K_sn start → end [N/m]", "RMS error [N]", "max error [N]")
    )
    body = tuple(
        (
            Cell(label),
            Cell(str(t["adapted_by"])),
            Cell(str(t["n_retunes"])),
            Cell(f"{t['K_sn_start']:.4g} → {t['K_sn_end']:.4g}"),
            Cell(_fmt(t["rms_error_N"])),
            Cell(_fmt(t["max_error_N"])),
        )
        for label, t in tracked
    )
    blocks: list[Block] = [Table(head, body), Para(((_TRACKING_NOTE, None),))]
    shown = [name for name in pictures if Path(name).stem == "tracking"]
    if shown:
        blocks.append(Picture(shown[0], "Measured force against the designed response, per log"))
    return Section("Force tracking against the designed response", blocks=blocks)


def _picture_sections(comp: Comparison, images: Sequence[tuple[str, str]]) -> list[Section]:
    labels = {lc.label for lc in comp.logs}
    per_log = {name: Path(name).stem for name, _ in images if Path(name).stem in labels}
    shown = [(name, title) for name, title in images if Path(name).stem != "tracking"]
    if not shown:
        return []
    out = [Section("Pictures")]
    for name, title in shown:
        heading = f"Log {per_log[name]}" if name in per_log else title
        out.append(Section(heading, level=3, blocks=[Picture(name, title)], tile=name in per_log))
    return out


def _shown_tables(comp: Comparison) -> set[str]:
    """Config tables worth showing: all but those of estimators that did not run."""
    # a name of ``stiffcli report``'s merged runs is the registry's with its run's label: "coba [run-a]"
    ran = {spec(name.split(" [", 1)[0]).table for name in _ran(comp)}
    return {t for lc in comp.logs for t in lc.config if t not in PARAMETER_TABLES or t in ran}


def _key_line(table: str, key: str, value: Any) -> str:
    return f"[{table}] " + dump_toml({table: {key: value}}).splitlines()[1]


def _config_section(comp: Comparison) -> Section:
    """The configuration shared by every log once, then each log's keys that differ from it."""
    tables = _shown_tables(comp)
    configs = [
        {(t, k): v for t, values in lc.config.items() if t in tables for k, v in values.items()} for lc in comp.logs
    ]
    keys = list(dict.fromkeys(key for config in configs for key in config))
    missing = object()
    shared = [key for key in keys if all(c.get(key, missing) == configs[0].get(key, missing) for c in configs)]
    shared_tables: dict[str, dict[str, Any]] = {}
    for t, k in shared:
        shared_tables.setdefault(t, {})[k] = configs[0][(t, k)]
    blocks: list[Block] = [Code(dump_toml(shared_tables).rstrip() or "(none)")]
    differing = [key for key in keys if key not in shared]
    if differing:
        body = tuple(
            (
                Cell(lc.label),
                Cell(
                    "; ".join(_key_line(t, k, c[(t, k)]) if (t, k) in c else f"[{t}] {k} not set" for t, k in differing)
                ),
            )
            for lc, c in zip(comp.logs, configs, strict=True)
        )
        blocks.insert(0, Para((("Shared by every log; each log's own values follow the block.", None),)))
        blocks.append(Table((Cell("log"), Cell("differs from the shared configuration")), body))
    elif len(comp.logs) > 1:
        blocks.insert(0, Para((("Every log has this configuration.", None),)))
    return Section("Configuration", blocks=blocks)


def report_document(
    comp: Comparison,
    rows: list[dict[str, Any]],
    aggregate: Sequence[dict[str, Any]],
    images: Sequence[tuple[str, str]],
    versions: dict[str, str],
) -> list[Section]:
    """The report's sections in order, with unique anchors (the table of contents is rendered)."""
    sections = [_aggregate_section(comp, aggregate), _per_log_section(comp, rows)]
    tracking = _tracking_section(comp, {name for name, _ in images})
    sections += [tracking] if tracking else []
    if comp.skipped:
        items = tuple((p, why, None) for p, why in comp.skipped.items())
        sections.append(Section("Logs left out", blocks=[Items(items)]))
    sections += _picture_sections(comp, images)
    notes = tuple((lc.label, "; ".join(lc.notes), None) for lc in comp.logs if lc.notes)
    sections.append(Section("Notes", blocks=[Items(notes) if notes else Para((("none", None),))]))
    sections.append(_config_section(comp))
    sections.append(Section("Versions", blocks=[Para(((", ".join(f"{k} {v}" for k, v in versions.items()), None),))]))
    seen: set[str] = set()
    for s in sections:
        ident = base = _slug(s.title) or "section"
        n = 1
        while ident in seen:
            n += 1
            ident = f"{base}-{n}"
        seen.add(ident)
        s.ident = ident
    return sections


def _intro(comp: Comparison) -> str:
    compared = [e for e in _ran(comp) if e != comp.baseline]
    text = f"{len(comp.logs)} log(s); estimators: {', '.join(compared)}"
    shown = comp.baseline if comp.baseline in _ran(comp) else None
    return text + (f"; position-based baseline: {shown}." if shown else ".")


TITLE = "stiffcli comparison"


# --- Markdown ------------------------------------------------------------------------------------


def _md_text(text: str) -> str:
    return text.replace("|", "\\|")


def _md_link(text: str, href: str | None) -> str:
    return f"[{text}]({href})" if href else text


def _md_block(block: Block) -> list[str]:
    if isinstance(block, Table):
        head = [_md_link(_md_text(c.text), c.href) for c in block.head]

        def cell(c: Cell) -> str:
            text = _md_text(c.text)
            return f"**{text}**" if c.best and text else text

        return [
            "| " + " | ".join(head) + " |",
            "|" + "---|" * len(head),
            *("| " + " | ".join(cell(c) for c in row) + " |" for row in block.body),
        ]
    if isinstance(block, Para):
        return ["".join(_md_link(text, href) for text, href in block.parts)]
    if isinstance(block, Items):
        return [f"- **{_md_link(name, href)}**: {text}" for name, text, href in block.items]
    if isinstance(block, Code):
        return ["```toml", block.text, "```"]
    if block.name.endswith(".pdf"):  # no Markdown viewer shows a PDF inline: a link to the file
        return [f"[{block.alt} (PDF)]({block.name})"]
    return [f"![{block.alt}]({block.name})"]


def render_markdown(comp: Comparison, sections: Sequence[Section]) -> str:
    """report.md: the pictures beside it, linked by name."""
    lines = [f"# {TITLE}", "", _intro(comp), "", "Contents:", ""]
    for s in sections:
        lines.append("  " * (s.level - 2) + f"- [{s.title}](#{s.ident})")
    lines.append("")
    for s in sections:
        lines += ["#" * s.level + f" {s.title}", ""]
        for block in s.blocks:
            lines += [*_md_block(block), ""]
    return "\n".join(lines)


# --- HTML ----------------------------------------------------------------------------------------


def _html_link(text: str, href: str | None) -> str:
    esc = html.escape
    return f'<a href="{esc(href)}">{esc(text)}</a>' if href else esc(text)


def _html_block(block: Block, folder: Path) -> str:
    if isinstance(block, Table):
        head = "".join(f"<th>{_html_link(c.text, c.href)}</th>" for c in block.head)
        body = "".join(
            "<tr>"
            + "".join(
                f'<td class="best">{html.escape(c.text)}</td>' if c.best else f"<td>{html.escape(c.text)}</td>"
                for c in row
            )
            + "</tr>"
            for row in block.body
        )
        return f'<div class="table"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'
    if isinstance(block, Para):
        return "<p>" + "".join(_html_link(text, href) for text, href in block.parts) + "</p>"
    if isinstance(block, Items):
        items = "".join(
            f"<li><b>{_html_link(name, href)}</b>: {html.escape(text)}</li>" for name, text, href in block.items
        )
        return f"<ul>{items}</ul>"
    if isinstance(block, Code):
        return f"<pre>{html.escape(block.text)}</pre>"
    if block.name.endswith(".pdf"):  # a browser shows no PDF in an <img>: the file beside the report
        return f'<figure><a href="{html.escape(block.name)}">{html.escape(block.alt)} (PDF)</a></figure>'
    data = base64.b64encode((folder / block.name).read_bytes()).decode()
    mime = "image/svg+xml" if block.name.endswith(".svg") else "image/png"
    return f'<figure><img alt="{html.escape(block.alt)}" src="data:{mime};base64,{data}"></figure>'


_STYLE = """body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1300px; padding: 0 1em;
  color: #222; }
table { border-collapse: collapse; font-size: 13px; } th, td { border: 1px solid #ccc; padding: 3px 6px; }
th { background: #f3f3f3; } td { text-align: right; } td:first-child, td:nth-child(2) { text-align: left; }
td { white-space: nowrap; } td:first-child, td:nth-child(2) { white-space: normal; overflow-wrap: anywhere; }
td.best { font-weight: bold; background: #e8f4e8; }
div.table { max-width: 100%; overflow-x: auto; } nav li { margin: 0.1em 0; }
figure { margin: 1em 0; } img { max-width: 100%; height: auto; }
div.tiles { display: grid; grid-template-columns: repeat(auto-fit, minmax(min(560px, 100%), 1fr)); gap: 0 1.5em; }
section.tile { min-width: 0; }
pre { background: #f7f7f7; padding: 1em; white-space: pre-wrap; overflow-wrap: anywhere; }
p, li { overflow-wrap: anywhere; }"""


def _html_contents(sections: Sequence[Section]) -> str:
    items, open_sub = "", False
    for s in sections:
        link = f'<a href="#{s.ident}">{html.escape(s.title)}</a>'
        if s.level == 3:
            items += ("" if open_sub else "<ul>") + f"<li>{link}</li>"
            open_sub = True
            continue
        items += ("</ul></li>" if open_sub else ("</li>" if items else "")) + f"<li>{link}"
        open_sub = False
    items += "</ul></li>" if open_sub else "</li>"
    return f'<nav id="contents"><b>Contents</b><ul>{items}</ul></nav>'


def _html_section(s: Section, folder: Path) -> str:
    return f'<h{s.level} id="{s.ident}">{html.escape(s.title)}</h{s.level}>\n' + "\n".join(
        _html_block(b, folder) for b in s.blocks
    )


def render_html(comp: Comparison, sections: Sequence[Section], folder: Path) -> str:
    """report.html, self-contained: the pictures in ``folder`` embedded, the logs' side by side."""
    parts: list[str] = []
    for i, s in enumerate(sections):
        tiled = s.tile and i > 0 and sections[i - 1].tile
        text = f'<section class="tile">{_html_section(s, folder)}</section>' if s.tile else _html_section(s, folder)
        opens = s.tile and not tiled
        closes = s.tile and (i + 1 == len(sections) or not sections[i + 1].tile)
        parts.append(('<div class="tiles">' if opens else "") + text + ("</div>" if closes else ""))
    body = "\n".join(parts)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{TITLE}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
{_STYLE}
</style></head><body>
<h1>{TITLE}</h1>
<p>{html.escape(_intro(comp))}</p>
{_html_contents(sections)}
{body}
</body></html>
"""

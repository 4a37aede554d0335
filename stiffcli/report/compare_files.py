"""The files of ``stiffcli compare``: metrics.csv, tracking.csv, summary.json, the pictures and a
self-contained report.html with report.md beside it, written whole or not at all.

The report grows with the logs and the estimators, not with a log's episodes or samples: the
episode medians are summarised (count, median, quartiles, range) and listed in full in
metrics.csv and summary.json; every picture has a fixed size in pixels.
"""

from __future__ import annotations

import base64
import contextlib
import html
import json
import os
import platform
import shutil
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli import __version__
from stiffcli.app.compare import Comparison, LogComparison
from stiffcli.config import dump_toml
from stiffcli.errors import StiffcliError
from stiffcli.io.atomic import staged_dir
from stiffcli.report.compare_figures import plot_consistency, plot_log, plot_scatter, plot_tracking
from stiffcli.report.store import ResultsStore, RunInfo, StoredLog, log_rows, stored_logs

__all__ = ["COMPARE_FILES", "REPORT_BUDGET_BYTES", "ComparisonWriter", "episode_summary", "write_comparison"]

COMPARE_FILES = ("metrics.csv", "tracking.csv", "summary.json", "report.html", "report.md")
# report.html (without its pictures) and report.md of five logs with four estimators each stay
# well within this, however long the logs (docs/baselines.md, "Long logs")
REPORT_BUDGET_BYTES = 200_000


def _metric_rows(comp: Comparison) -> list[dict[str, Any]]:
    rows = []
    for lc in comp.logs:
        for name in comp.estimators:
            row: dict[str, Any] = {
                "log": lc.label,
                "path": str(lc.path),
                "estimator": name,
                "role": "baseline" if name == comp.baseline else "estimator",
            }
            if name in lc.unavailable:
                row["available"] = False
                row["reason"] = lc.unavailable[name]
            else:
                row["available"] = True
                row["reason"] = ""
                for key, value in lc.metrics[name].items():
                    row[key] = (
                        ";".join("" if v is None else f"{v:.6g}" for v in value) if isinstance(value, list) else value
                    )
            rows.append(row)
    return rows


def _metrics_csv(rows: list[dict[str, Any]]) -> str:
    import pandas as pd

    return pd.DataFrame(rows).to_csv(index=False, lineterminator="\n")


def _versions() -> dict[str, str]:
    out = {"stiffcli": __version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "pandas", "matplotlib", "mcap", "rosbags"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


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
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join("–" if v is None else f"{v:.4g}" for v in value)
    return str(value)


_TABLE_KEYS = (
    "time_to_band_s",
    "steady_state_error",
    "rmse",
    "median_relative_error",
    "episodes",
    "consistency_ratio",
    "spurious_free_space",
    "episode_medians",
)
_HEADERS = {
    "time_to_band_s": "time to ±5 % [s]",
    "steady_state_error": "steady-state error",
    "rmse": "RMSE [N/m]",
    "median_relative_error": "median rel. error",
    "episodes": "contact episodes",
    "consistency_ratio": "consistency (max/min)",
    "spurious_free_space": "free space > 50 N/m",
    "episode_medians": "episode medians [N/m]",
}
_DEFINITIONS = (
    ("time to ±5 %", "from the start of the first contact until the estimate enters ±5 % of the truth and stays"),
    ("steady-state error", "|median estimate − truth| / truth over the last 20 % of each contact, averaged"),
    ("RMSE, median rel. error", "over contact samples where the truth is known"),
    ("consistency (max/min)", "largest over smallest episode median: 1 means every contact with the object agrees"),
    (
        "free space > 50 N/m",
        "share of samples outside contact whose estimate exceeds 50 N/m in magnitude (a held value counts)",
    ),
    (
        "episode medians",
        "median estimate in each contact episode (contact: |force − free-space force| above [contact] enter, "
        "0.5 N by default, with hysteresis); with several episodes their median (IQR, range), "
        "each episode's in metrics.csv",
    ),
)


_TRACKING_NOTE = (
    "RMS and largest difference between the measured force and the designed critically damped response "
    "to the input force (the force a matched K_sn would give); tracking.csv has the numbers."
)


def _tracking_table(comp: Comparison) -> tuple[list[str], list[list[str]]] | None:
    rows = [(lc.label, lc.tracking) for lc in comp.logs if lc.tracking is not None]
    if not rows:
        return None
    head = ["log", "K_sn adapted by", "retunes", "K_sn start → end [N/m]", "RMS error [N]", "max error [N]"]
    body = [
        [
            label,
            str(t["adapted_by"]),
            str(t["n_retunes"]),
            f"{t['K_sn_start']:.4g} → {t['K_sn_end']:.4g}",
            _fmt(t["rms_error_N"]),
            _fmt(t["max_error_N"]),
        ]
        for label, t in rows
    ]
    return head, body


def _intro(comp: Comparison) -> str:
    compared = [e for e in comp.estimators if e != comp.baseline]
    text = f"{len(comp.logs)} log(s); estimators: {', '.join(compared)}"
    return text + (f"; position-based baseline: {comp.baseline}." if comp.baseline else ".")


def _table(rows: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    head = ["log", "estimator", *(_HEADERS[k] for k in _TABLE_KEYS)]
    body = []
    for r in rows:
        if not r["available"]:
            body.append([r["log"], r["estimator"], f"not run: {r['reason']}", *[""] * (len(_TABLE_KEYS) - 1)])
        else:
            body.append(
                [
                    r["log"],
                    r["estimator"] + (" (baseline)" if r["role"] == "baseline" else ""),
                    *[_cell(r, k) for k in _TABLE_KEYS],
                ]
            )
    return head, body


def _cell(row: dict[str, Any], key: str) -> str:
    if key == "episode_medians":  # joined by ";" for metrics.csv
        text = row.get(key) or ""
        return episode_summary([float(v) if v else None for v in text.split(";")] if text else [])
    value = row.get(key)
    return value if isinstance(value, str) else _fmt(value)


def _summary(comp: Comparison, versions: dict[str, str]) -> dict[str, Any]:
    return {
        "stiffcli_version": __version__,
        "versions": versions,
        "estimators": comp.estimators,
        "baseline": comp.baseline,
        "logs": [
            {
                "log": lc.label,
                "path": str(lc.path),
                "metrics": lc.metrics,
                "unavailable": lc.unavailable,
                "notes": lc.notes,
                "config": lc.config,
                "tracking": lc.tracking,
            }
            for lc in comp.logs
        ],
        "skipped": comp.skipped,
    }


def _cross_pictures(
    folder: Path, scatter: Comparison, consistency: Comparison, tracked: list[LogComparison]
) -> list[tuple[str, str]]:
    """Draw the pictures across logs into ``folder``; (file name, title) of each, in report order."""
    images: list[tuple[str, str]] = []
    if plot_scatter(folder / "estimated_vs_true.png", scatter):
        images.append(("estimated_vs_true.png", "Estimated against true stiffness"))
    if plot_consistency(folder / "consistency.png", consistency):
        images.append(("consistency.png", "Consistency across contact episodes"))
    if tracked:
        plot_tracking(folder / "tracking.png", tracked)
        images.append(("tracking.png", "Force tracking against the designed response"))
    return images


def write_comparison(comp: Comparison, outdir: Path, *, force: bool = False, plots: bool = True) -> list[str]:
    """Write metrics.csv, summary.json, report.html (images embedded) and report.md with its images,
    from a comparison held whole (``ComparisonWriter`` streams one into a results store instead).

    Returns the names of the files written. Raises OutputError as ``staged_dir`` does.
    """
    run = RunInfo(tuple(comp.estimators), comp.baseline)
    stored = [s for lc in comp.logs for s in stored_logs(log_rows([lc], content="", config="", run=run))]
    with _staged(outdir, force=force, labels=[lc.label for lc in comp.logs], ours=()) as tmp:
        if plots:
            for lc in comp.logs:
                plot_log(tmp / f"{lc.label}.png", lc)
        return _write_report(tmp, comp, stored, plots=plots)


@contextlib.contextmanager
def _staged(outdir: Path, *, force: bool, labels: Sequence[str], ours: tuple[str, ...]) -> Iterator[Path]:
    """The staging folder of compare's files in ``outdir``: every file it owns there is replaced
    (those of an earlier comparison too), ``ours`` (the results store inside) is left alone."""
    pictures = tuple(f"{label}.png" for label in labels)
    owned = (
        COMPARE_FILES
        + ("estimated_vs_true.png", "consistency.png", "tracking.png")
        + pictures
        + _previous_pictures(outdir)
    )
    with staged_dir(outdir, force=force, owned=owned, ours=ours) as tmp:
        yield tmp


def _write_report(tmp: Path, comp: Comparison, stored: list[StoredLog], *, plots: bool) -> list[str]:
    """Everything but the per-log pictures (already in ``tmp``), from the logs' stored rows."""
    light = Comparison(
        logs=[s.entry for s in stored], estimators=comp.estimators, baseline=comp.baseline, skipped=comp.skipped
    )
    rows = _metric_rows(light)
    versions = _versions()
    tracked = [s.entry for s in stored if s.entry.tracking is not None]
    (tmp / "metrics.csv").write_text(_metrics_csv(rows))
    if tracked:
        (tmp / "tracking.csv").write_text(_metrics_csv([{"log": lc.label, **(lc.tracking or {})} for lc in tracked]))
    summary = _summary(light, versions)
    (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json) + "\n")
    images: list[tuple[str, str]] = []
    if plots:
        scatter = replace(light, logs=[s.scatter for s in stored])
        images = _cross_pictures(tmp, scatter, light, [s.tracking for s in stored if s.tracking is not None])
        images += [(f"{lc.label}.png", lc.label) for lc in light.logs]
    (tmp / "report.md").write_text(_markdown(light, rows, images, versions))
    (tmp / "report.html").write_text(_html(light, rows, images, versions, tmp))
    return sorted(p.name for p in tmp.iterdir())


class ComparisonWriter:
    """compare's outputs, streamed: ``take`` gets each log's entries as they are complete, draws
    their pictures and appends their rows to the results store (each part whole); ``finish``
    builds the report of the run's logs from the store's rows and pictures in a staging folder
    and moves it into ``outdir`` in one step. The store may live inside ``outdir`` (``results/``,
    left alone by the final step) or anywhere else."""

    def __init__(
        self,
        outdir: Path,
        store: ResultsStore,
        run: RunInfo,
        keys: Callable[[Path], tuple[str, str]],
        *,
        force: bool = False,
        plots: bool = True,
    ) -> None:
        self.outdir, self.store, self.run, self.keys = outdir, store, run, keys
        self.force, self.plots = force, plots
        self.taken = 0

    @contextlib.contextmanager
    def keeping(self) -> Iterator[None]:
        """Within, an error that stops the run after some logs were taken says that their results
        are kept in the store, and how to go on."""
        try:
            yield
        except StiffcliError as err:
            if not self.taken:
                raise
            raise type(err)(
                f"{err}; the {self.taken} log(s) done are kept in the results store {self.store.path}: "
                "add --resume to go on without estimating them again"
            ) from err

    def take(self, entries: list[LogComparison]) -> None:
        """Draw the per-log pictures of one log's entries, then write its part of the store."""
        if not entries:
            return
        content, config = self.keys(entries[0].path)
        if self.plots:
            for lc in entries:
                with self.store.new_picture(content, config, lc.label) as tmp:
                    plot_log(tmp, lc)
        self.store.write(log_rows(entries, content=content, config=config, run=self.run), content, config)
        self.taken += 1

    def done(self, path: Path, label: str) -> bool:
        """Whether the store has this log's results under this run's configuration (and, with
        pictures, its per-log pictures): ``compare --resume`` skips it."""
        return self.store.has(*self.keys(path), label, pictures=self.plots)

    def finish(self, comp: Comparison) -> list[str]:
        """Write the report of the run's logs (``comp.labels``, in order, but those left out).

        Returns the names of the files written. Raises OutputError as ``staged_dir`` does, or for
        a part of the store that cannot be read.
        """
        stored = []
        for path, label in comp.labels.items():
            if path in comp.skipped:
                continue
            content, config = self.keys(Path(path))
            entries = stored_logs(self.store.read([(content, config)]))
            for s in entries:  # the part may have been written under other names (by an identical log)
                _relabel(s, Path(path), f"{label}-{s.entry.axis}" if len(entries) > 1 else label)
            stored.extend(entries)
        ours = (self.store.path.name,) if self.store.path.parent.resolve() == self.outdir.resolve() else ()
        with _staged(self.outdir, force=self.force, labels=[s.entry.label for s in stored], ours=ours) as tmp:
            if self.plots:
                for s in stored:
                    _link(self.store.picture(s.content, s.config, s.entry.label), tmp / f"{s.entry.label}.png")
            return _write_report(tmp, comp, stored, plots=self.plots)


def _relabel(stored: StoredLog, path: Path, label: str) -> None:
    for entry in (stored.entry, stored.scatter, stored.tracking):
        if entry is not None:
            entry.path, entry.label = path, label


def _link(source: Path, target: Path) -> None:
    """``source`` at ``target`` too: a hard link where the file system allows, else a copy."""
    try:
        os.link(source, target)
    except OSError:
        shutil.copyfile(source, target)


def _previous_pictures(outdir: Path) -> tuple[str, ...]:
    """Per-log pictures of an earlier comparison in ``outdir`` (from its summary.json), so that a
    forced rerun does not leave them beside the new ones."""
    try:
        old = json.loads((outdir / "summary.json").read_text())
        return tuple(f"{entry['log']}.png" for entry in old.get("logs", []))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return ()


def _json(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _config_text(comp: Comparison) -> str:
    first = comp.logs[0].config if comp.logs else {}
    return dump_toml(first) if first else ""


def _markdown(
    comp: Comparison, rows: list[dict[str, Any]], images: list[tuple[str, str]], versions: dict[str, str]
) -> str:
    head, body = _table(rows)
    lines = [
        "# stiffcli comparison",
        "",
        _intro(comp),
        "",
        "## Metrics",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in body),
        "",
        *(f"- **{name}**: {text}" for name, text in _DEFINITIONS),
        "",
        "The numbers behind every picture are in metrics.csv (definitions: docs/baselines.md).",
        "",
    ]
    tracking = _tracking_table(comp)
    if tracking:
        head_t, body_t = tracking
        lines += [
            "## Force tracking against the designed response",
            "",
            "| " + " | ".join(head_t) + " |",
            "|" + "---|" * len(head_t),
            *("| " + " | ".join(row) + " |" for row in body_t),
            "",
            _TRACKING_NOTE,
            "",
        ]
    if comp.skipped:
        lines += ["## Logs left out", "", *(f"- {p}: {why}" for p, why in comp.skipped.items()), ""]
    for name, title in images:
        lines += [f"## {title}", "", f"![{title}]({name})", ""]
    lines += [
        "## Configuration (first log)",
        "",
        "```toml",
        _config_text(comp).rstrip(),
        "```",
        "",
        "## Versions",
        "",
        *(f"- {k} {v}" for k, v in versions.items()),
        "",
    ]
    return "\n".join(lines)


def _html_table(head: list[str], body: list[list[str]]) -> str:
    esc = html.escape
    return (
        "<table><thead><tr>"
        + "".join(f"<th>{esc(h)}</th>" for h in head)
        + "</tr></thead><tbody>"
        + "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in body)
        + "</tbody></table>"
    )


def _html_figures(images: list[tuple[str, str]], folder: Path) -> str:
    esc = html.escape
    figures = ""
    for name, title in images:
        data = base64.b64encode((folder / name).read_bytes()).decode()
        figures += (
            f'<figure><img alt="{esc(title)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{esc(title)}</figcaption></figure>\n"
        )
    return figures


def _html_sections(comp: Comparison) -> tuple[str, str, str]:
    """The tracking table, the logs left out and the notes, as HTML."""
    esc = html.escape
    skipped = ""
    if comp.skipped:
        skipped = (
            "<h2>Logs left out</h2><ul>"
            + "".join(f"<li>{esc(p)}: {esc(why)}</li>" for p, why in comp.skipped.items())
            + "</ul>"
        )
    notes = "".join(f"<li><b>{esc(lc.label)}</b>: {esc('; '.join(lc.notes))}</li>" for lc in comp.logs if lc.notes)
    tracking_html = ""
    tracking = _tracking_table(comp)
    if tracking:
        tracking_html = (
            "<h2>Force tracking against the designed response</h2>"
            + _html_table(*tracking)
            + f"<p>{esc(_TRACKING_NOTE)}</p>"
        )
    return tracking_html, skipped, notes


_STYLE = """body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; font-size: 13px; } th, td { border: 1px solid #ccc; padding: 3px 6px; }
th { background: #f3f3f3; } td { text-align: right; } td:first-child, td:nth-child(2) { text-align: left; }
figure { margin: 1.5em 0; } img { max-width: 100%; } pre { background: #f7f7f7; padding: 1em; }"""


def _html(
    comp: Comparison, rows: list[dict[str, Any]], images: list[tuple[str, str]], versions: dict[str, str], folder: Path
) -> str:
    esc = html.escape
    tracking_html, skipped, notes = _html_sections(comp)
    vers = ", ".join(f"{esc(k)} {esc(v)}" for k, v in versions.items())
    definitions = "".join(f"<li><b>{esc(name)}</b>: {esc(text)}</li>" for name, text in _DEFINITIONS)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>stiffcli comparison</title>
<style>
{_STYLE}
</style></head><body>
<h1>stiffcli comparison</h1>
<p>{esc(_intro(comp))}</p>
<h2>Metrics</h2>
{_html_table(*_table(rows))}
<ul>{definitions}</ul>
<p>The numbers behind every picture are in <a href="metrics.csv">metrics.csv</a> (definitions: docs/baselines.md).</p>
{tracking_html}
{skipped}
<h2>Pictures</h2>
{_html_figures(images, folder)}
<h2>Notes</h2><ul>{notes or "<li>none</li>"}</ul>
<h2>Configuration (first log)</h2><pre>{esc(_config_text(comp))}</pre>
<h2>Versions</h2><p>{vers}</p>
</body></html>
"""

"""The files of ``stiffcli compare``: metrics.csv, aggregate.csv, tracking.csv, summary.json, the
pictures and a self-contained report.html with report.md beside it (stiffcli.report.document),
written whole or not at all.

The report grows with the logs and the estimators, not with a log's episodes or samples: the
episode medians are summarised (count, median, quartiles, range) and listed in full in
metrics.csv and summary.json; every picture has a fixed size in pixels.
"""

from __future__ import annotations

import csv
import io
import json
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli import __version__
from stiffcli.analysis.aggregate import AGGREGATE_COLUMNS, aggregate_rows
from stiffcli.app.compare import Comparison
from stiffcli.config import PICTURE_FORMATS, PlotOptions
from stiffcli.io.atomic import staged_dir
from stiffcli.io.remote import read_bytes
from stiffcli.report.compare_figures import plot_consistency, plot_log, plot_scatter, plot_tracking
from stiffcli.report.document import episode_summary, render_html, render_markdown, report_document

__all__ = ["COMPARE_FILES", "REPORT_BUDGET_BYTES", "episode_summary", "write_comparison"]

COMPARE_FILES = ("metrics.csv", "aggregate.csv", "tracking.csv", "summary.json", "report.html", "report.md")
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


def _aggregate_csv(aggregate: list[dict[str, Any]]) -> str:
    """aggregate.csv: one row per estimator, "" for none, ``best`` joined by ";", floats exact."""

    def text(value: Any) -> str:
        if value is None:
            return ""
        if isinstance(value, list):
            return ";".join(value)
        return repr(value) if isinstance(value, float) else str(value)

    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(AGGREGATE_COLUMNS)
    writer.writerows([text(row[c]) for c in AGGREGATE_COLUMNS] for row in aggregate)
    return out.getvalue()


def _summary(comp: Comparison, versions: dict[str, str], aggregate: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "stiffcli_version": __version__,
        "versions": versions,
        "estimators": comp.estimators,
        "baseline": comp.baseline,
        "aggregate": aggregate,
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


def _pictures(comp: Comparison, folder: Path, pictures: PlotOptions) -> list[tuple[str, str]]:
    """Draw every picture into ``folder`` in each format of ``pictures``; (file name, title) of
    each, in report order, the file being the one the report shows: the PNG, else the SVG, else
    the PDF."""
    shown = next(f for f in ("png", "svg", "pdf") if f in pictures.formats)
    formats, dpi = pictures.formats, pictures.dpi
    images: list[tuple[str, str]] = []
    if plot_scatter(folder / "estimated_vs_true.png", comp, formats=formats, dpi=dpi):
        images.append((f"estimated_vs_true.{shown}", "Estimated against true stiffness"))
    if plot_consistency(folder / "consistency.png", comp, formats=formats, dpi=dpi):
        images.append((f"consistency.{shown}", "Consistency across contact episodes"))
    tracked = [lc for lc in comp.logs if lc.tracking is not None]
    if tracked:
        plot_tracking(folder / "tracking.png", tracked, formats=formats, dpi=dpi)
        images.append((f"tracking.{shown}", "Force tracking against the designed response"))
    for lc in comp.logs:
        plot_log(folder / f"{lc.label}.png", lc, formats=formats, dpi=dpi)
        images.append((f"{lc.label}.{shown}", f"{lc.label}"))
    return images


def _every_format(stems: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{stem}.{fmt}" for stem in stems for fmt in PICTURE_FORMATS)


def write_comparison(
    comp: Comparison,
    outdir: Path,
    *,
    force: bool = False,
    plots: bool = True,
    pictures: PlotOptions | None = None,
) -> list[str]:
    """Write metrics.csv, aggregate.csv, summary.json, report.html (images embedded) and report.md
    with its images (each in the formats of ``pictures``, PNG by default).

    Returns the names of the files written. Raises OutputError as ``staged_dir`` does.
    """
    rows = _metric_rows(comp)
    aggregate = aggregate_rows(rows)
    versions = _versions()
    stems = ("estimated_vs_true", "consistency", "tracking", *(lc.label for lc in comp.logs))
    owned = COMPARE_FILES + _every_format(stems) + _every_format(_previous_pictures(outdir))
    tracked = [lc for lc in comp.logs if lc.tracking is not None]
    with staged_dir(outdir, force=force, owned=owned) as tmp:
        (tmp / "metrics.csv").write_text(_metrics_csv(rows))
        (tmp / "aggregate.csv").write_text(_aggregate_csv(aggregate))
        if tracked:
            (tmp / "tracking.csv").write_text(
                _metrics_csv([{"log": lc.label, **(lc.tracking or {})} for lc in tracked])
            )
        summary = _summary(comp, versions, aggregate)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json) + "\n")
        images = _pictures(comp, tmp, pictures or PlotOptions()) if plots else []
        document = report_document(comp, rows, aggregate, images, versions)
        (tmp / "report.md").write_text(render_markdown(comp, document))
        (tmp / "report.html").write_text(render_html(comp, document, tmp))
        return sorted(p.name for p in tmp.iterdir())


def _previous_pictures(outdir: Path) -> tuple[str, ...]:
    """The names (without suffix) of the per-log pictures of an earlier comparison in ``outdir``
    (from its summary.json), so that a forced rerun does not leave them beside the new ones."""
    try:
        old = json.loads(read_bytes(outdir / "summary.json"))  # local or at a URL
        return tuple(str(entry["log"]) for entry in old.get("logs", []))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):  # RemoteError is an OSError
        return ()


def _json(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")

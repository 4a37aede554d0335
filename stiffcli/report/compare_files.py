"""The files of ``stiffcli compare``: metrics.csv, aggregate.csv, tracking.csv, summary.json, the
pictures and a self-contained report.html with report.md beside it (stiffcli.report.document),
written whole or not at all.

The report grows with the logs and the estimators, not with a log's episodes or samples: the
episode medians are summarised (count, median, quartiles, range) and listed in full in
metrics.csv and summary.json; every picture has a fixed size in pixels.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import platform
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli import __version__
from stiffcli.analysis.aggregate import AGGREGATE_COLUMNS, aggregate_rows
from stiffcli.app.compare import Comparison, LogComparison
from stiffcli.config import PICTURE_FORMATS, PlotOptions
from stiffcli.errors import StiffcliError
from stiffcli.io.atomic import staged_dir
from stiffcli.io.remote import as_path, read_bytes
from stiffcli.report.compare_figures import plot_consistency, plot_log, plot_scatter, plot_tracking
from stiffcli.report.document import episode_summary, render_html, render_markdown, report_document
from stiffcli.report.store import LogPart, ResultsStore, RunInfo, StoredLog, log_rows, stored_logs

__all__ = [
    "COMPARE_FILES",
    "REPORT_BUDGET_BYTES",
    "ComparisonWriter",
    "episode_summary",
    "write_comparison",
    "write_stored_report",
]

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


def _shown(pictures: PlotOptions) -> str:
    """The format the report shows: the PNG, else the SVG, else the PDF."""
    return next(f for f in ("png", "svg", "pdf") if f in pictures.formats)


def _cross_pictures(
    folder: Path, scatter: Comparison, consistency: Comparison, tracked: list[LogComparison], pictures: PlotOptions
) -> list[tuple[str, str]]:
    """Draw the pictures across logs into ``folder`` in each format of ``pictures``; (file name,
    title) of each, in report order, the file being the one the report shows."""
    shown, formats, dpi = _shown(pictures), pictures.formats, pictures.dpi
    images: list[tuple[str, str]] = []
    if plot_scatter(folder / "estimated_vs_true.png", scatter, formats=formats, dpi=dpi):
        images.append((f"estimated_vs_true.{shown}", "Estimated against true stiffness"))
    if plot_consistency(folder / "consistency.png", consistency, formats=formats, dpi=dpi):
        images.append((f"consistency.{shown}", "Consistency across contact episodes"))
    if tracked:
        plot_tracking(folder / "tracking.png", tracked, formats=formats, dpi=dpi)
        images.append((f"tracking.{shown}", "Force tracking against the designed response"))
    return images


def _every_format(stems: Sequence[str]) -> tuple[str, ...]:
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
    with its images (each in the formats of ``pictures``, PNG by default), from a comparison held
    whole (``ComparisonWriter`` streams one into a results store instead).

    Returns the names of the files written. Raises OutputError as ``staged_dir`` does.
    """
    pictures = pictures or PlotOptions()
    run = RunInfo(tuple(comp.estimators), comp.baseline)
    stored = [s for lc in comp.logs for s in stored_logs(log_rows([lc], content="", config="", run=run))]
    with _staged(outdir, force=force, labels=[lc.label for lc in comp.logs], ours=()) as tmp:
        if plots:
            for lc in comp.logs:
                plot_log(tmp / f"{lc.label}.png", lc, formats=pictures.formats, dpi=pictures.dpi)
        return _write_report(tmp, comp, stored, plots=plots, pictures=pictures)


@contextlib.contextmanager
def _staged(outdir: Path, *, force: bool, labels: Sequence[str], ours: tuple[str, ...]) -> Iterator[Path]:
    """The staging folder of compare's files in ``outdir``: every file it owns there is replaced
    (those of an earlier comparison too), ``ours`` (the results store inside) is left alone."""
    stems = ("estimated_vs_true", "consistency", "tracking", *labels)
    owned = COMPARE_FILES + _every_format(stems) + _every_format(_previous_pictures(outdir))
    with staged_dir(outdir, force=force, owned=owned, ours=ours, ending=True) as tmp:  # the command's last output
        yield tmp


def _write_report(
    tmp: Path, comp: Comparison, stored: list[StoredLog], *, plots: bool, pictures: PlotOptions
) -> list[str]:
    """Everything but the per-log pictures (already in ``tmp``), from the logs' stored rows."""
    light = Comparison(
        logs=[s.entry for s in stored], estimators=comp.estimators, baseline=comp.baseline, skipped=comp.skipped
    )
    rows = _metric_rows(light)
    aggregate = aggregate_rows(rows)
    versions = _versions()
    tracked = [s.entry for s in stored if s.entry.tracking is not None]
    (tmp / "metrics.csv").write_text(_metrics_csv(rows))
    (tmp / "aggregate.csv").write_text(_aggregate_csv(aggregate))
    if tracked:
        (tmp / "tracking.csv").write_text(_metrics_csv([{"log": lc.label, **(lc.tracking or {})} for lc in tracked]))
    summary = _summary(light, versions, aggregate)
    (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False, default=_json) + "\n")
    images: list[tuple[str, str]] = []
    if plots:
        scatter = replace(light, logs=[s.scatter for s in stored])
        trackings = [s.tracking for s in stored if s.tracking is not None]
        images = _cross_pictures(tmp, scatter, light, trackings, pictures)
        per_log = [(f"{lc.label}.{_shown(pictures)}", lc.label) for lc in light.logs]
        images += [(name, title) for name, title in per_log if (tmp / name).is_file()]  # a part may have none
    document = report_document(light, rows, aggregate, images, versions)
    (tmp / "report.md").write_text(render_markdown(light, document))
    (tmp / "report.html").write_text(render_html(light, document, tmp))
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
        pictures: PlotOptions | None = None,
    ) -> None:
        self.outdir, self.store, self.run, self.keys = outdir, store, run, keys
        self.force, self.plots, self.pictures = force, plots, pictures or PlotOptions()
        self.taken = 0
        self.known: dict[str, tuple[str, str]] = {}  # (content, config) of each log, found once (or sent with its part)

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

    def take(self, entries: list[LogComparison], part: LogPart | None = None) -> None:
        """Put the per-log pictures of one log's entries into the store, then write its part:
        ``part`` where it was made where the log was compared (``log_part``; its pictures drawn
        there too, if it has them), else made here from the entries' traces."""
        if not entries:
            return
        if part is not None:
            self.known[str(entries[0].path)] = part.content, part.config
        content, config = self._keys_of(entries[0].path)
        if self.plots:
            formats, dpi = self.pictures.formats, self.pictures.dpi
            for lc in entries:
                with self.store.new_pictures(content, config, lc.label, formats) as tmp:
                    if part is not None and lc.label in part.pictures:
                        for fmt, data in part.pictures[lc.label].items():
                            (tmp.parent / f"{lc.label}.{fmt}").write_bytes(data)
                    else:
                        plot_log(tmp, lc, formats=formats, dpi=dpi)
        rows = part.rows if part is not None else log_rows(entries, content=content, config=config, run=self.run)
        self.store.write(rows, content, config)
        self.taken += 1

    def done(self, path: Path, label: str) -> bool:
        """Whether the store has this log's results under this run's configuration (and, with
        pictures, its per-log pictures): ``compare --resume`` skips it."""
        return self.store.has(*self._keys_of(path), label, pictures=self.pictures.formats if self.plots else ())

    def _keys_of(self, path: Path) -> tuple[str, str]:
        """A log's (content hash, config hash), found with ``keys`` once per log (a log at a URL
        is fetched for them once), or as its part brought them."""
        if str(path) not in self.known:
            self.known[str(path)] = self.keys(path)
        return self.known[str(path)]

    def finish(self, comp: Comparison) -> list[str]:
        """Write the report of the run's logs (``comp.labels``, in order, but those left out).

        Returns the names of the files written. Raises OutputError as ``staged_dir`` does, or for
        a part of the store that cannot be read.
        """
        stored = []
        for path, label in comp.labels.items():
            if path in comp.skipped:
                continue
            content, config = self._keys_of(as_path(path))  # a URL stays one
            entries = stored_logs(self.store.read([(content, config)]))
            for s in entries:  # the part may have been written under other names (by an identical log)
                _relabel(s, as_path(path), f"{label}-{s.entry.axis}" if len(entries) > 1 else label)
            stored.extend(entries)
        ours = (self.store.path.name,) if self.store.path.parent.resolve() == self.outdir.resolve() else ()
        return write_stored_report(
            self.outdir,
            comp,
            stored,
            lambda s, fmt, target: self.store.copy_picture(s.content, s.config, s.entry.label, fmt, target),
            force=self.force,
            plots=self.plots,
            pictures=self.pictures,
            ours=ours,
        )


def write_stored_report(
    outdir: Path,
    comp: Comparison,
    stored: Sequence[StoredLog],
    place_picture: Callable[[StoredLog, str, Path], None],
    *,
    force: bool = False,
    plots: bool = True,
    pictures: PlotOptions | None = None,
    ours: tuple[str, ...] = (),
) -> list[str]:
    """Write compare's report of the ``stored`` entries into ``outdir`` in one step: metrics.csv,
    aggregate.csv, summary.json, the pictures across logs (drawn again) and report.*, with each
    entry's per-log picture in each format put at its place by ``place_picture(entry, fmt, target)``
    (linked, copied or downloaded; an entry without one has none). ``comp`` gives the estimators,
    the baseline and the logs left out.

    Returns the names of the files written. Raises OutputError as ``staged_dir`` does.
    """
    pictures = pictures or PlotOptions()
    with _staged(outdir, force=force, labels=[s.entry.label for s in stored], ours=ours) as tmp:
        if plots:
            for s in stored:
                for fmt in pictures.formats:
                    place_picture(s, fmt, tmp / f"{s.entry.label}.{fmt}")
        return _write_report(tmp, comp, list(stored), plots=plots, pictures=pictures)


def _relabel(stored: StoredLog, path: Path, label: str) -> None:
    for entry in (stored.entry, stored.scatter, stored.tracking):
        if entry is not None:
            entry.path, entry.label = path, label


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

"""The files of ``stiffcli estimate``: estimates.csv, summary.json and stiffness.png, written whole
or not at all."""

from __future__ import annotations

import contextlib
import dataclasses
import json
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from stiffcli import __version__
from stiffcli.analysis.summary import EstimateSummary
from stiffcli.app.estimate import AxisEstimate, EstimateResult
from stiffcli.config import PICTURE_FORMATS, PlotOptions
from stiffcli.io import csv_text
from stiffcli.io.atomic import staged_dir, writing_into
from stiffcli.io.csv import write_csv_columns
from stiffcli.io.timebase import TimeInfo

__all__ = [
    "OUTPUT_FILES",
    "EstimateOutputs",
    "estimate_columns",
    "estimate_outputs",
    "estimates_table",
    "summary_json",
    "write_estimate_outputs",
]

# every format stiffness.* can be written in: a rerun with other formats (or --no-plots) leaves no stale one
OUTPUT_FILES = ("estimates.csv", "summary.json", *(f"stiffness.{fmt}" for fmt in PICTURE_FORMATS))


def estimate_columns(result: EstimateResult) -> dict[str, np.ndarray]:
    """The columns of estimates.csv after ``t``: one per estimator, then ``<estimator>.<quality>``;
    with several axes ``coba_x, coba_y, ..., coba_x.quality, ...``."""
    axes = result.axes
    suffix = (lambda a: f"_{a.axis}") if result.several else (lambda a: "")
    names = [tr.name for tr in axes[0].traces]
    columns = {f"{n}{suffix(a)}": a.traces[i].estimate for i, n in enumerate(names) for a in axes}
    for i, n in enumerate(names):
        for a in axes:
            columns.update({f"{n}{suffix(a)}.{key}": v for key, v in a.traces[i].extra.items()})
    return columns


def estimates_table(result: EstimateResult) -> str:
    """estimates.csv as text."""
    return csv_text(result.t, estimate_columns(result))


def _estimator_json(s: EstimateSummary) -> dict[str, Any]:
    out: dict[str, Any] = {
        "final": s.final,
        "median_in_contact": s.median_in_contact,
        "episodes": [{"start_s": e.start_s, "end_s": e.end_s, "median": e.median} for e in s.episodes],
    }
    if s.truth is not None:
        out["time_to_band_from_contact_s"] = s.truth.time_to_band_from_contact_s
        if s.truth.judged:
            out["median_relative_error_in_contact_pct"] = s.truth.median_relative_error_in_contact_pct
    if s.convergence is not None:
        out["converged"] = s.convergence.converged
        out["convergence"] = {**dataclasses.asdict(s.convergence), "reasons": list(s.convergence.reasons)}
        del out["convergence"]["converged"]
    return out


def _stamps_json(time: TimeInfo, *, resampled: bool) -> dict[str, Any] | None:
    """The log's own stamps, before any resampling: how irregular the recording was."""
    if time.stamps is None:
        return None
    return {"resampled": resampled, **dataclasses.asdict(time.stamps)}


def _axis_json(a: AxisEstimate) -> dict[str, Any]:
    log, time = a.log, a.time
    out = {
        "stiffcli_version": __version__,
        "log": str(log.path),
        "samples": len(log),
        "duration_s": float(log.t[-1] - log.t[0]),
        "time": {
            "rate_hz": time.rate_hz,
            "median_period_s": time.median_period,
            "max_jitter_s": time.max_jitter,
            "jittered_periods": time.jittered,
        },
        "stamps": _stamps_json(time, resampled=bool(a.config.log.resample)),
        "signals": dict(log.sources),
        "topics": dict(log.timing),
        "notes": list(log.notes),
        "config_sources": list(a.config.sources),
        "config": a.config.tables(),
        "truth_known": a.truth is not None,
        "contact": _contact_json(a),
        "contact_episodes": [{"start_s": float(log.t[e.start]), "end_s": float(log.t[e.stop - 1])} for e in a.episodes],
        "estimators": {name: _estimator_json(s) for name, s in a.summaries.items()},
        "warnings": list(a.warnings),
    }
    if a.normal is not None:
        out["normal"] = {
            "vector": list(a.normal.vector),
            "angle_from_z_deg": a.normal.angle_from_z_deg,
            "spread_deg": a.normal.spread_deg,
            "rule": a.normal.rule,
        }
    return out


def _contact_json(a: AxisEstimate) -> dict[str, Any] | None:
    c = a.contact
    if c is None:
        return None
    return {
        "rule": c.rule,
        "free_space_force_N": c.free_space_force,
        "enter_N": c.enter,
        "exit_N": c.exit,
        "min_duration_s": c.min_duration,
    }


_COMMON = ("stiffcli_version", "log", "samples", "duration_s", "time", "config_sources")


def summary_json(result: EstimateResult) -> dict[str, Any]:
    """summary.json: one axis flat; several with what the axes share at the top, the rest per axis."""
    if not result.several:
        return _axis_json(result.axes[0])
    per_axis = {a.axis: _axis_json(a) for a in result.axes}
    out = {key: per_axis[result.axes[0].axis][key] for key in _COMMON}
    out["axes"] = {ax: {k: v for k, v in entry.items() if k not in _COMMON} for ax, entry in per_axis.items()}
    return out


class EstimateOutputs:
    """The outputs of one log being staged (``estimate_outputs``): estimates.csv, started from the
    estimates alone, then summary.json and the figure from the judged result."""

    def __init__(
        self, folder: Path, outdir: Path, pool: ThreadPoolExecutor, *, plots: bool, pictures: PlotOptions | None
    ) -> None:
        self._folder = folder
        self._outdir = outdir
        self._pool = pool
        self._plots = plots
        self._pictures = pictures
        self._table: Future[None] | None = None

    def start_table(self, result: EstimateResult) -> None:
        """Start writing estimates.csv on a thread (the CSV writer releases the GIL): it needs
        only the time stamps and the estimates, which ``estimate_log`` hands over before judging
        them (its ``on_estimates``)."""
        self._table = self._pool.submit(
            write_csv_columns, self._folder / "estimates.csv", result.t, estimate_columns(result)
        )

    def finish(self, result: EstimateResult) -> None:
        """summary.json and, with plots, the figure; then wait for estimates.csv (started here if
        it was not)."""
        if self._table is None:
            self.start_table(result)
        assert self._table is not None
        with writing_into(self._outdir):
            summary = json.dumps(summary_json(result), indent=2, allow_nan=False) + "\n"
            (self._folder / "summary.json").write_text(summary)
            if self._plots:
                title = f"{result.axes[0].log.path.name} — stiffness estimate"
                draw_stiffness(result.axes, self._folder / "stiffness.png", title=title, pictures=self._pictures)
            self._table.result()


@contextlib.contextmanager
def estimate_outputs(
    outdir: Path, *, plots: bool = True, pictures: PlotOptions | None = None, force: bool = False, ending: bool = False
) -> Iterator[EstimateOutputs]:
    """Stage estimates.csv, summary.json and (with ``plots``) stiffness.png (or the formats and dpi
    ``pictures`` asks for: stiffness.pdf, ...) for ``outdir``: when the block ends they move into
    it, whole; on any exception, nothing does. ``outdir`` is checked first, before the block
    runs; the block may read the log (its errors pass as they are). ``finish`` must be called in
    the block. ``ending``: the command's last output (``staged_dir``'s).

    Raises:
        OutputError: if ``outdir`` is not empty and ``force`` is False, or cannot be written.
    """
    staged = staged_dir(outdir, force=force, owned=OUTPUT_FILES, reading=True, ending=ending)
    with staged as tmp, ThreadPoolExecutor(1) as pool:
        yield EstimateOutputs(tmp, outdir, pool, plots=plots, pictures=pictures)


def write_estimate_outputs(
    result: EstimateResult,
    outdir: Path,
    *,
    plots: bool = True,
    pictures: PlotOptions | None = None,
    force: bool = False,
) -> None:
    """Write the outputs of a judged result into ``outdir``, whole or not at all
    (``estimate_outputs``; the figure is drawn while estimates.csv is written).

    Raises:
        OutputError: if ``outdir`` is not empty and ``force`` is False, or cannot be written.
    """
    with estimate_outputs(outdir, plots=plots, pictures=pictures, force=force) as outputs:
        outputs.finish(result)


def _settled(a: AxisEstimate) -> dict[str, float]:
    """The log time [s] from which each estimate stays within ±5 % of the truth, where it does."""
    out: dict[str, float] = {}
    if not a.episodes:
        return out
    onset = float(a.log.t[a.episodes[0].start])
    for name, s in a.summaries.items():
        if s.truth is not None and s.truth.time_to_band_from_contact_s is not None:
            out[name] = onset + float(s.truth.time_to_band_from_contact_s)
    return out


def draw_stiffness(
    axes: Sequence[AxisEstimate], path: Path, *, title: str, pictures: PlotOptions | None = None
) -> None:
    """stiffness.png (``path``; and the other formats of ``pictures`` beside it): force and
    estimates per axis (see ``stiffcli.report.plot``)."""
    from stiffcli.report.plot import AxisPanel, draw_figure, prepare_figure

    panels = [
        AxisPanel(
            a.axis,
            a.log.signals,
            {tr.name: tr.estimate for tr in a.traces},
            a.episodes,
            contact_rule=a.contact.legend if a.contact is not None else "",
            settled=_settled(a),
        )
        for a in axes
    ]
    pictures = pictures or PlotOptions()
    spec = prepare_figure(title=title, t=axes[0].log.t, panels=panels, dpi=pictures.dpi)
    draw_figure(spec, path, formats=pictures.formats)

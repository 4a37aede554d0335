"""``stiffcli train-anne``: ANNE's network bank trained from labelled runs, written as a model file."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from stiffcli.anne.train import TRUTH, TrainingRun, TrainOptions, TrainReport, build_datasets, require_torch, train_bank
from stiffcli.app.estimate import estimate_log
from stiffcli.config import UserConfig
from stiffcli.errors import OutputError, StiffcliError
from stiffcli.estimators.anne import AnneModel
from stiffcli.estimators.coba import Coba, CobaParams
from stiffcli.io import find_logs
from stiffcli.io.atomic import reserved_file, save_aside

__all__ = ["training_runs", "train_anne"]


def training_runs(runs: Sequence[Path], labels: str, user: UserConfig) -> Iterator[TrainingRun]:
    """Each of the logs ``runs`` (as ``find_logs`` gives them) read with COBA over it; labelled
    with its stiffness signal (``labels="truth"``) or with COBA's accepted estimates.

    Raises:
        StiffcliError: an unreadable run, one without labels, or one whose K_sn changes.
    """
    for path in runs:
        result = estimate_log(path, estimators=(Coba.name,), user=user)
        on_axis = result.axes[0]
        log = on_axis.log
        k_sn_signal = log.signals.get("nominal_stiffness")
        k_sn = float(k_sn_signal[0]) if k_sn_signal is not None else on_axis.config.model.nominal_stiffness
        if k_sn_signal is not None and not np.all(k_sn_signal == k_sn):
            raise StiffcliError(f"{path}: the nominal stiffness changes during the run; a run must train one network")
        if labels == TRUTH:
            if "stiffness" not in log.signals:
                raise StiffcliError(f"{path} has no stiffness signal to train on; use --labels coba")
            values = log.signals["stiffness"]
            usable = np.isfinite(values) & (values > 0)
        else:
            trace = on_axis.traces[0]
            values = trace.estimate
            accepted = np.cumsum(trace.extra["quality"] >= on_axis.config.of(CobaParams.TABLE).g_min) > 0
            usable = accepted & np.isfinite(values) & (values > 0)
        yield TrainingRun(path, k_sn, log.signals["force"], log.signals["command"], values, usable)


def train_anne(
    paths: Sequence[Path],
    out: Path,
    options: TrainOptions,
    *,
    user: UserConfig | None = None,
    force: bool = False,
    progress: Callable[[float, int, int, float], None] | None = None,
    on_run: Callable[[int, int, Path], None] | None = None,
) -> tuple[AnneModel, TrainReport]:
    """Build the data sets, train the bank and write the model file (whole or not at all, mode
    0666 & ~umask). ``out`` is checked, and a temporary file made beside it, before any run is read.
    ``on_run(done, total, path)`` follows each run as it has been read, then
    ``progress(K_T, member, epoch, validation RMSE)`` each epoch of training (``train_bank``).

    Raises:
        StiffcliError: see ``training_runs`` and ``build_datasets``, and when PyTorch is not
            installed. OutputError: ``out`` is one of the runs, a folder or not a regular file; it
            exists and ``force`` is False; its folder cannot be written (all before training); the
            file cannot be written after training (the message says where the model was kept).
    """
    require_torch()
    runs = find_logs(paths)
    if out.resolve() in {p.resolve() for p in runs}:
        raise OutputError(f"{out} is one of the training runs; outputs never replace an input: choose another -o")
    with reserved_file(out, force=force, example="anne.pt", ending=True) as tmp:  # checked before the runs are read
        read = training_runs(runs, options.labels, user or UserConfig())
        datasets, report = build_datasets(_followed(read, len(runs), on_run), options)
        model = train_bank(datasets, options, report, progress)
        _write_model(model, tmp, out)
    return model, report


def _followed(
    runs: Iterator[TrainingRun], total: int, on_run: Callable[[int, int, Path], None] | None
) -> Iterator[TrainingRun]:
    """``runs``, calling ``on_run`` as each one has been read."""
    for done, run in enumerate(runs, start=1):
        if on_run:
            on_run(done, total, run.path)
        yield run


def _write_model(model: AnneModel, tmp: Path, out: Path) -> None:
    """Write the model file into ``tmp`` (beside ``out``); if that fails (a full disk), keep the
    training in the temporary folder and say where.

    Raises:
        OutputError: naming the cause and where the model was kept, if anywhere.
    """
    data = model.to_bytes()
    try:
        tmp.write_bytes(data)
    except OSError as err:
        kept = save_aside(data, prefix=f"stiffcli-anne-{out.stem}-", suffix=out.suffix or ".pt")
        where = f"the trained model was saved to {kept} instead" if kept else "the trained model could not be saved"
        raise OutputError(f"cannot write {out}: {err.strerror or err}; {where}") from err

"""Build ANNE's training sets from runs and fit one network per training nominal stiffness.

Each run's nominal stiffness (its ``nominal_stiffness`` signal, else its model parameters) decides
which network it trains. Labels are the run's ``stiffness`` signal, or with ``labels="coba"`` COBA's
estimate where the truth is unknown (the thesis's bootstrap, sec. 7.4.2). Random instants per run
give the samples; 75 % train, 25 % validate. The thesis trained with Levenberg-Marquardt; here each
network is fitted full-batch with L-BFGS (a quasi-Newton method) in float64, stopping after
``patience`` epochs without a better validation error.
"""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stiffcli import __version__
from stiffcli.errors import ConfigError, StiffcliError
from stiffcli.estimators.anne import (
    MAX_HIDDEN,
    MAX_LAGS,
    MAX_MEMBERS,
    MAX_STRIDE,
    REPRESENTATIONS,
    AnneModel,
    AnneNetwork,
    input_windows,
)
from stiffcli.estimators.coba import Coba

__all__ = [
    "LABELS",
    "TRUTH",
    "TrainOptions",
    "TrainReport",
    "TrainingRun",
    "build_datasets",
    "require_torch",
    "train_bank",
]


TRUTH = "truth"
LABELS = (TRUTH, Coba.name)  # train on the logged true stiffness, or on COBA's estimate


# the largest value of each whole-number option: the model file's own bounds (AnneModel.check),
# and a training's work and memory
_BOUNDS = {
    "hidden": MAX_HIDDEN,
    "samples_per_run": 10**6,
    "lags_y": MAX_LAGS,
    "lags_u": MAX_LAGS,
    "max_epochs": 10**5,
    "patience": 10**5,
    "stride": MAX_STRIDE,
    "members": MAX_MEMBERS,
}


@dataclass(frozen=True)
class TrainOptions:
    """How to train (``stiffcli train-anne`` options)."""

    labels: str = TRUTH
    hidden: int = 10
    samples_per_run: int = 400
    seed: int = 0
    lags_y: int = 10
    lags_u: int = 10
    representation: str = "scaled"
    stride: int = 20  # 11 blocks of 20 samples: a window of 0.26 s at T_s = 1.2 ms
    max_epochs: int = 300
    patience: int = 5
    validation: float = 0.25
    members: int = 3

    def __post_init__(self) -> None:
        if self.labels not in LABELS:
            raise ConfigError(f"--labels must be {' or '.join(LABELS)}, got {self.labels!r}")
        if self.representation not in REPRESENTATIONS:
            raise ConfigError(f"--representation must be {', '.join(REPRESENTATIONS)}, got {self.representation!r}")
        if self.representation == "thesis" and self.stride != 1:
            raise ConfigError("the thesis representation (eq. 5.4) takes consecutive samples: use --stride 1")
        for name, high in _BOUNDS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= high:
                option = "lags" if name in ("lags_y", "lags_u") else name.replace("_", "-")  # --lags sets both
                raise ConfigError(f"--{option} must be a whole number in [1, {high}], got {value!r}")
        if not 0.0 < self.validation < 1.0:
            raise ConfigError(f"the validation share must be between 0 and 1, got {self.validation!r}")

    def windows(self, force: np.ndarray, command: np.ndarray) -> tuple[np.ndarray, int]:
        """The network inputs these options describe, over a run (see ``input_windows``)."""
        return input_windows(
            force,
            command,
            lags_y=self.lags_y,
            lags_u=self.lags_u,
            representation=self.representation,
            stride=self.stride,
        )


@dataclass
class TrainReport:
    """What training did, per network."""

    runs: dict[float, int] = field(default_factory=dict)  # K_T -> runs
    samples: dict[float, int] = field(default_factory=dict)
    epochs: dict[float, int] = field(default_factory=dict)
    train_rmse: dict[float, float] = field(default_factory=dict)
    val_rmse: dict[float, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class TrainingRun:
    """One labelled run, as read from its log.

    Attributes:
        path: the log (for messages).
        k_sn: the nominal stiffness the run was controlled with [N/m]: the network it trains.
        force, command: y_k [N] and u_k [m/s^2], shape (N,).
        labels: the stiffness to learn per sample [N/m], shape (N,).
        usable: the samples whose label may be learnt, shape (N,).
    """

    path: Path
    k_sn: float
    force: np.ndarray
    command: np.ndarray
    labels: np.ndarray
    usable: np.ndarray


def build_datasets(
    runs: Iterable[TrainingRun], options: TrainOptions
) -> tuple[dict[float, tuple[np.ndarray, np.ndarray]], TrainReport]:
    """Input windows and labels per training nominal stiffness K_T: ``options.samples_per_run``
    random usable instants of each run, drawn in the order of ``runs``.

    Raises:
        StiffcliError: no usable samples in any run.
    """
    rng = np.random.default_rng(options.seed)
    report = TrainReport()
    parts: dict[float, list[tuple[np.ndarray, np.ndarray]]] = {}
    for run in runs:
        X, first = options.windows(run.force, run.command)
        rows = np.flatnonzero(run.usable[first:])
        if rows.size == 0:
            report.notes.append(f"{run.path}: no usable samples")
            continue
        pick = rng.choice(rows, size=min(options.samples_per_run, rows.size), replace=False)
        parts.setdefault(run.k_sn, []).append((X[pick], run.labels[first + pick]))
        report.runs[run.k_sn] = report.runs.get(run.k_sn, 0) + 1
    if not parts:
        raise StiffcliError("no training samples in the runs given")
    datasets = {k: (np.concatenate([p[0] for p in v]), np.concatenate([p[1] for p in v])) for k, v in parts.items()}
    for k, (_, y) in datasets.items():
        report.samples[k] = int(y.shape[0])
    return datasets, report


def _split(n: int, options: TrainOptions, j: int, k_t: float) -> tuple[np.ndarray, np.ndarray]:
    """The training and validation rows of network ``j``'s ``n`` samples (one split for its members)."""
    order = np.random.default_rng([options.seed, j]).permutation(n)
    n_val = max(1, int(round(options.validation * n)))
    val, tr = order[:n_val], order[n_val:]
    if tr.size < 2:
        raise StiffcliError(f"too few samples to train the network for K_T = {k_t:g} N/m ({n})")
    return tr, val


def _fit_network(
    k_t: float,
    X: np.ndarray,
    y: np.ndarray,
    options: TrainOptions,
    j: int,
    member: int,
    progress: Callable[[float, int, int, float], None] | None,
) -> tuple[AnneNetwork, int]:
    """One network: its split, scaling, full-batch L-BFGS epochs until validation stops improving."""
    tr, val = _split(y.shape[0], options, j, k_t)
    x_mean, x_std = X[tr].mean(axis=0), X[tr].std(axis=0)
    x_std = np.where(x_std > 0, x_std, 1.0)
    y_mean, y_std = float(y[tr].mean()), float(y[tr].std()) or 1.0
    Z, T = (X - x_mean) / x_std, (y - y_mean) / y_std
    each_epoch = functools.partial(progress, k_t, member) if progress else None
    state, epoch = _lbfgs_fit(Z, T, tr, val, options, _torch_seed(options.seed, j, member), y_std, each_epoch)
    W1, b1 = state["0.weight"], state["0.bias"]
    W2, b2 = state["2.weight"][0], float(state["2.bias"][0])
    network = AnneNetwork(
        k_t=float(k_t), W1=W1, b1=b1, W2=W2, b2=b2, x_mean=x_mean, x_std=x_std, y_mean=y_mean, y_std=y_std
    )
    pred = network.predict(X)
    train_rmse = float(np.sqrt(np.mean((pred[tr] - y[tr]) ** 2)))
    val_rmse = float(np.sqrt(np.mean((pred[val] - y[val]) ** 2)))
    fields = {**network.__dict__, "train_rmse": train_rmse, "val_rmse": val_rmse, "member": member}
    return AnneNetwork(**fields), epoch


def _torch_seed(seed: int, j: int, member: int) -> int:
    """The initial weights' seed of member ``member`` of network ``j`` (member 0: as before members)."""
    if member == 0:
        return seed * 1000 + j
    return int(np.random.SeedSequence([seed, j, member]).generate_state(1)[0])


def _lbfgs_fit(
    Z_np: np.ndarray,
    T_np: np.ndarray,
    tr: np.ndarray,
    val: np.ndarray,
    options: TrainOptions,
    torch_seed: int,
    y_std: float,
    progress: Callable[[int, float], None] | None,
) -> tuple[dict[str, np.ndarray], int]:
    """Fit the tanh network to the scaled inputs ``Z_np`` and targets ``T_np``: full-batch L-BFGS
    epochs on the ``tr`` rows until the error on the ``val`` rows has not improved for
    ``patience`` epochs. Returns the best weights ("0.*" hidden, "2.*" output layer) and the
    number of epochs run. ``progress(epoch, validation RMSE [N/m])`` follows every epoch."""
    import torch

    Z = torch.from_numpy(Z_np)
    T = torch.from_numpy(T_np)
    torch.manual_seed(torch_seed)
    net = torch.nn.Sequential(
        torch.nn.Linear(Z_np.shape[1], options.hidden), torch.nn.Tanh(), torch.nn.Linear(options.hidden, 1)
    ).double()
    opt = torch.optim.LBFGS(net.parameters(), lr=1.0, max_iter=20, history_size=50, line_search_fn="strong_wolfe")
    tr_idx, val_idx = torch.from_numpy(tr), torch.from_numpy(val)

    def loss_on(idx: torch.Tensor) -> torch.Tensor:
        return torch.mean((net(Z[idx]).squeeze(1) - T[idx]) ** 2)

    def closure() -> torch.Tensor:
        opt.zero_grad()
        loss = loss_on(tr_idx)
        loss.backward()
        return loss

    best, best_state, since, epoch = math.inf, None, 0, 0
    for epoch in range(1, options.max_epochs + 1):  # noqa: B007 - the last epoch is reported
        opt.step(closure)
        with torch.no_grad():
            v = float(loss_on(val_idx))
        if progress:
            progress(epoch, math.sqrt(v) * y_std)
        if not math.isfinite(best) or v < best * (1 - 1e-9):
            best, since = v, 0
            best_state = {k: t.clone() for k, t in net.state_dict().items()}
        else:
            since += 1
            if since >= options.patience:
                break
    if best_state is not None:
        net.load_state_dict(best_state)
    state = {k: t.detach().numpy().copy() for k, t in net.state_dict().items()}  # "0.*" hidden, "2.*" output
    return state, epoch


@contextlib.contextmanager
def _one_thread() -> Iterator[None]:
    """Run torch on one thread: a parallel reduction sums in an order that depends on the thread
    count, so the weights (and the model file) would differ between machines. For networks this
    small one thread is also faster than several competing for the cores."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def require_torch() -> None:
    """Training needs PyTorch, an optional dependency (the ``anne`` extra); inference does not.

    Raises:
        StiffcliError: PyTorch cannot be imported, naming the extra that installs it.
    """
    try:
        import torch  # noqa: F401
    except ImportError:
        raise StiffcliError("train-anne needs PyTorch: pip install 'stiffcli[anne]'") from None


def train_bank(
    datasets: dict[float, tuple[np.ndarray, np.ndarray]],
    options: TrainOptions,
    report: TrainReport | None = None,
    progress: Callable[[float, int, int, float], None] | None = None,
) -> AnneModel:
    """Fit one network per K_T; deterministic for a given seed, on any CPU and thread count.
    ``progress(K_T, member, epoch, validation RMSE [N/m])`` is called after every epoch of every
    network (members numbered from 0).

    Raises:
        StiffcliError: PyTorch is not installed.
    """
    require_torch()
    report = report or TrainReport()
    networks: list[AnneNetwork] = []
    k_all = np.concatenate([y for _, y in datasets.values()])
    for j, k_t in enumerate(sorted(datasets)):
        X, y = datasets[k_t]
        members = []
        with _one_thread():
            for member in range(options.members):
                network, epochs = _fit_network(float(k_t), X, y, options, j, member, progress)
                members.append(network)
                report.epochs[float(k_t)] = report.epochs.get(float(k_t), 0) + epochs
        networks.extend(members)
        # the errors of ANN<K_T>, the mean of its members, on the split they share
        tr, val = _split(y.shape[0], options, j, float(k_t))
        pred = np.mean([n.predict(X) for n in members], axis=0)
        report.train_rmse[float(k_t)] = float(np.sqrt(np.mean((pred[tr] - y[tr]) ** 2)))
        report.val_rmse[float(k_t)] = float(np.sqrt(np.mean((pred[val] - y[val]) ** 2)))
    return AnneModel(
        networks=tuple(networks),
        lags_y=options.lags_y,
        lags_u=options.lags_u,
        representation=options.representation,
        stride=options.stride,
        k_s_range=(float(k_all.min()), float(k_all.max())),
        stiffcli_version=__version__,
        info={
            "labels": options.labels,
            "hidden": options.hidden,
            "samples_per_run": options.samples_per_run,
            "seed": options.seed,
            "optimizer": "L-BFGS (full batch, float64)",
            "patience": options.patience,
            "members": options.members,
        },
    )

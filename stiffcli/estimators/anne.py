"""ANNE, the artificial-neural-network estimator (thesis ch. 5).

A bank of small feed-forward networks, one per training nominal stiffness K_T^(j), each mapping a
window of measured forces and commands to a stiffness estimate K_s,k^(j); a fusion module
(sec. 5.3.2, eqs. 5.6-5.11) fits a polynomial of order m through the n estimates whose K_T are
nearest the current K_sn and evaluates it at K_sn.

Inputs (``representation``):

- ``"thesis"``: eq. 5.4, [y_k, ..., y_{k-8}, u_{k-1}, ..., u_{k-9}] (lags configurable);
- ``"diff"`` (default): the force window as differences [y_k - y_{k-1}, ..., y_{k-8} - y_{k-9}] with
  the same command lags. The stiffness lives in the small changes of a large, slowly varying force;
  differences expose them to the network (see docs/anne.md for the figures).

Inference here is numpy only (the model file holds plain arrays), one batch of windows over a whole
log; ``step`` keeps the window and gives the same numbers. Training (stiffcli.anne) uses PyTorch.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from stiffcli.errors import ConfigError, ModelFileError, check_range
from stiffcli.estimators.base import MAX_MAGNITUDE, EstimatorTrace, check_magnitudes, require_signals

__all__ = ["AnneNetwork", "AnneModel", "AnneParams", "Anne", "input_windows", "fuse", "MODEL_FORMAT"]

MODEL_FORMAT = "stiffcli-anne"
MODEL_VERSION = 1


@dataclass(frozen=True)
class AnneNetwork:
    """One network: tanh hidden layer, linear output, with its input and output scaling."""

    k_t: float
    W1: np.ndarray  # (hidden, inputs)
    b1: np.ndarray  # (hidden,)
    W2: np.ndarray  # (hidden,)
    b2: float
    x_mean: np.ndarray  # (inputs,)
    x_std: np.ndarray  # (inputs,)
    y_mean: float
    y_std: float
    train_rmse: float = float("nan")
    val_rmse: float = float("nan")

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Stiffness estimates [N/m] for windows X of shape (N, inputs)."""
        # W1 ((X - mean) / std) + b1, with the input scaling folded into the weights
        W1s = self.W1 / self.x_std
        b1s = self.b1 - W1s @ self.x_mean
        H = np.tanh(X @ W1s.T + b1s)
        return (H @ self.W2 + self.b2) * self.y_std + self.y_mean


@dataclass(frozen=True)
class AnneModel:
    """A trained bank: its networks and what they were trained on."""

    networks: tuple[AnneNetwork, ...]
    lags_y: int = 9
    lags_u: int = 9
    representation: str = "diff"
    stride: int = 1
    k_s_range: tuple[float, float] = (0.0, 0.0)
    stiffcli_version: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def k_t(self) -> np.ndarray:
        return np.array([n.k_t for n in self.networks])

    def windows(self, force: np.ndarray, command: np.ndarray) -> tuple[np.ndarray, int]:
        """The networks' inputs over a log (see ``input_windows``) and the index of the first."""
        return input_windows(
            force,
            command,
            lags_y=self.lags_y,
            lags_u=self.lags_u,
            representation=self.representation,
            stride=self.stride,
        )

    def save(self, path: Path) -> None:
        """Write the model file (see ``to_bytes``) at ``path``."""
        Path(path).write_bytes(self.to_bytes())

    def to_bytes(self) -> bytes:
        """The model file: arrays and JSON metadata as one ``torch.save`` archive (needs PyTorch;
        ``load`` does not). Made in memory, so a full disk is an OSError of the one write that
        follows, and the bytes do not depend on the file's name."""
        import io

        import torch

        meta = {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "lags_y": self.lags_y,
            "lags_u": self.lags_u,
            "representation": self.representation,
            "stride": self.stride,
            "k_s_range": list(self.k_s_range),
            "stiffcli_version": self.stiffcli_version,
            "info": self.info,
            "networks": [
                {
                    "k_t": n.k_t,
                    "b2": n.b2,
                    "y_mean": n.y_mean,
                    "y_std": n.y_std,
                    "train_rmse": _num(n.train_rmse),
                    "val_rmse": _num(n.val_rmse),
                }
                for n in self.networks
            ],
        }
        tensors = {}
        for j, n in enumerate(self.networks):
            for key in ("W1", "b1", "W2", "x_mean", "x_std"):
                tensors[f"{j}.{key}"] = torch.from_numpy(np.ascontiguousarray(getattr(n, key), dtype=np.float64))
        buffer = io.BytesIO()
        torch.save({"meta": json.dumps(meta), "tensors": tensors}, buffer)
        return buffer.getvalue()

    @classmethod
    def load(cls, path: Path) -> AnneModel:
        """Read a model file (as ``torch.save`` wrote it) without PyTorch and without executing code
        from it: :mod:`stiffcli.estimators.torchfile` admits only tensors, dicts and strings.

        Raises:
            ModelFileError: missing, corrupt or not a stiffcli ANNE model.
        """
        from stiffcli.estimators import torchfile

        if not Path(path).is_file():
            raise ModelFileError(f"ANNE model not found: {path}; train one with stiffcli train-anne")
        try:
            data = torchfile.load(path)
            meta = json.loads(data["meta"])
            if meta.get("format") != MODEL_FORMAT:
                raise ModelFileError(f"{path} is not a stiffcli ANNE model")
            if int(meta.get("version", 0)) > MODEL_VERSION:
                raise ModelFileError(f"{path} was written by a newer stiffcli (model version {meta['version']})")
            tensors = data["tensors"]
            networks = []
            for j, n in enumerate(meta["networks"]):
                arrays = {k: _float_array(tensors[f"{j}.{k}"]) for k in ("W1", "b1", "W2", "x_mean", "x_std")}
                networks.append(
                    AnneNetwork(
                        k_t=float(n["k_t"]),
                        b2=float(n["b2"]),
                        y_mean=float(n["y_mean"]),
                        y_std=float(n["y_std"]),
                        train_rmse=_num(n.get("train_rmse")),
                        val_rmse=_num(n.get("val_rmse")),
                        **arrays,
                    )
                )
            model = cls(
                networks=tuple(networks),
                lags_y=int(meta["lags_y"]),
                lags_u=int(meta["lags_u"]),
                representation=str(meta["representation"]),
                stride=int(meta.get("stride", 1)),
                k_s_range=tuple(meta["k_s_range"]),
                stiffcli_version=str(meta.get("stiffcli_version", "")),
                info=dict(meta.get("info", {})),
            )
        except ModelFileError:
            raise
        except Exception as err:  # zipfile, pickle and json raise many kinds on a damaged file
            raise ModelFileError(f"{path} is not a readable stiffcli ANNE model ({type(err).__name__}: {err})") from err
        model.check()
        return model

    def check(self) -> None:
        n_in = input_size(self.lags_y, self.lags_u, self.representation)
        if not self.networks:
            raise ModelFileError("the ANNE model has no networks")
        for n in self.networks:
            if (
                n.W1.ndim != 2
                or n.W1.shape[1] != n_in
                or n.b1.shape != (n.W1.shape[0],)
                or n.W2.shape != (n.W1.shape[0],)
            ):
                raise ModelFileError(f"the network for K_T = {n.k_t:g} has inconsistent shapes")
        if len(set(self.k_t.tolist())) != len(self.networks):
            raise ModelFileError("the ANNE model has two networks for one K_T")


def _float_array(value: Any) -> np.ndarray:
    """A tensor of the model file as float64 (the file holds float64 tensors; anything else is damage)."""
    if not (isinstance(value, np.ndarray) and value.dtype == np.float64):
        raise ValueError(f"a network array is {type(value).__name__}, not a float64 tensor")
    return value


def _num(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return float("nan")
    return v if math.isfinite(v) else float("nan")


def input_size(lags_y: int, lags_u: int, representation: str) -> int:
    """Inputs per window: lags_y force values (or differences) and lags_u commands."""
    del representation  # both representations have lags_y force terms
    return lags_y + lags_u


def input_windows(
    force: np.ndarray, command: np.ndarray, *, lags_y: int, lags_u: int, representation: str, stride: int = 1
) -> tuple[np.ndarray, int]:
    """The network input at every sample that has a full window, and the index of the first one.

    Row i belongs to sample k = first + i. With S = ``stride``:

    - "thesis" (eq. 5.4, S = 1): [y_k ... y_{k-lags_y+1}, u_{k-1} ... u_{k-lags_u}];
    - "diff": force changes over S samples, [y_k - y_{k-S}, ..., y_{k-(lags_y-1)S} - y_{k-lags_y S}], and
      the commands averaged over the same S-sample blocks, [mean(u_{k-1} .. u_{k-S}), ...]. With S = 1
      these are the force differences and the command lags of eq. 5.4.
    """
    y = np.asarray(force, dtype=float)
    u = np.asarray(command, dtype=float)
    n = y.shape[0]
    S = int(stride)
    if representation == "thesis":
        first = max(lags_y - 1, lags_u)
    else:
        first = S * max(lags_y, lags_u)
    if n <= first:
        return np.empty((0, lags_y + lags_u)), first
    if representation == "thesis":
        Y = sliding_window_view(y, lags_y)[first - lags_y + 1 :, ::-1]
        U = sliding_window_view(u, lags_u)[first - lags_u : n - lags_u, ::-1]
        return np.concatenate([Y, U], axis=1), first
    k = np.arange(first, n)[:, None]
    Y = y[k - S * np.arange(lags_y)] - y[k - S * np.arange(1, lags_y + 1)]
    means = sliding_window_view(u, S).mean(axis=1)  # means[j] = mean(u_j .. u_{j+S-1})
    U = means[k - S * np.arange(1, lags_u + 1)]
    return np.concatenate([Y, U], axis=1), first


def fuse(
    k_t: np.ndarray, estimates: np.ndarray, k_sn: np.ndarray, *, order: int = 1, neighbours: int = 2
) -> np.ndarray:
    """Fusion (eqs. 5.6-5.11): per sample, a polynomial of ``order`` through the ``neighbours``
    networks whose K_T are nearest K_sn, evaluated at K_sn.

    estimates: (N, J) per-network estimates; k_sn: (N,). Outside the trained K_T range the polynomial
    through the nearest networks is extrapolated.
    """
    J = k_t.shape[0]
    n = min(neighbours, J)
    m = min(order, n - 1)
    out = np.empty(estimates.shape[0])
    for value in np.unique(k_sn):
        rows = k_sn == value
        nearest = np.sort(np.argsort(np.abs(k_t - value), kind="stable")[:n])
        if m == 0:
            out[rows] = estimates[rows][:, nearest].mean(axis=1)
            continue
        scale = max(float(np.max(np.abs(k_t[nearest]))), 1.0)  # keeps the Vandermonde matrix tame
        X = np.vander(k_t[nearest] / scale, m + 1, increasing=True)  # eq. 5.10
        A = np.linalg.lstsq(X, estimates[rows][:, nearest].T, rcond=None)[0]  # eq. 5.11, (m+1, rows)
        x = (value / scale) ** np.arange(m + 1)
        out[rows] = x @ A  # eq. 5.7
    return out


@dataclass(frozen=True)
class AnneParams:
    """ANNE options ([anne] table).

    Attributes:
        model: path of the model file written by ``stiffcli train-anne``.
        order: order m of the fusion polynomial.
        neighbours: number n of networks, nearest K_sn, in the regression set (n > m).
        initial_estimate: held until the first full input window [N/m]; None means K_sn.
    """

    TABLE: ClassVar[str] = "anne"  # the config table of these parameters

    model: str = ""
    order: int = 1
    neighbours: int = 2
    initial_estimate: float | None = None

    def __post_init__(self) -> None:
        for name in ("order", "neighbours"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "order" else 1):
                bound = ">= 0" if name == "order" else ">= 1"
                raise ConfigError(f"[anne] {name} must be a whole number {bound}, got {v!r}")
        if self.neighbours <= self.order:
            raise ConfigError(f"[anne] neighbours ({self.neighbours}) must exceed order ({self.order})")
        check_range("[anne] order", self.order, 0, 20)
        check_range("[anne] neighbours", self.neighbours, 1, 1000, "networks")
        if self.initial_estimate is not None:
            if not isinstance(self.initial_estimate, (int, float)) or isinstance(self.initial_estimate, bool):
                raise ConfigError(f"[anne] initial_estimate must be a stiffness [N/m], got {self.initial_estimate!r}")
            check_range("[anne] initial_estimate", self.initial_estimate, 0.0, 1e9, "N/m")


_BLOCK = 16384  # windows evaluated at once by Anne.run


class Anne:
    """ANNE over one task axis; needs ``force`` and ``command`` (and uses ``nominal_stiffness``)."""

    name = "anne"
    required_signals: tuple[str, ...] = ("force", "command")

    def __init__(self, params: AnneParams, model: AnneModel, nominal_stiffness: float) -> None:
        self.params, self.model = params, model
        self.nominal = float(nominal_stiffness)
        self._initial = self.nominal if params.initial_estimate is None else float(params.initial_estimate)
        self.reset()

    def reset(self) -> None:
        m = self.model
        size = max(m.lags_y, m.lags_u) * (m.stride if m.representation == "diff" else 1) + 1
        self._y: list[float] = []
        self._u: list[float] = []
        self._size = size

    def _estimate(self, X: np.ndarray, k_sn: np.ndarray) -> np.ndarray:
        # only the networks that fusion uses for some K_sn of the log are evaluated (the others stay NaN)
        k_t = self.model.k_t
        n = min(self.params.neighbours, k_t.shape[0])
        used = np.zeros(k_t.shape[0], dtype=bool)
        for value in np.unique(k_sn):
            used[np.argsort(np.abs(k_t - value), kind="stable")[:n]] = True
        per_net = np.full((X.shape[0], k_t.shape[0]), np.nan)
        for j in np.flatnonzero(used):
            per_net[:, j] = self.model.networks[j].predict(X)
        return fuse(self.model.k_t, per_net, k_sn, order=self.params.order, neighbours=self.params.neighbours)

    def step(self, sample: Mapping[str, float]) -> float:
        if abs(float(sample["force"])) > MAX_MAGNITUDE or abs(float(sample["command"])) > MAX_MAGNITUDE:
            check_magnitudes(sample, self.required_signals, "anne")
        self._y.append(float(sample["force"]))
        self._u.append(float(sample["command"]))
        del self._y[: -self._size]
        del self._u[: -self._size]
        X, _ = self.model.windows(np.array(self._y), np.array(self._u))
        if X.shape[0] == 0:
            return self._initial
        k_sn = float(sample.get("nominal_stiffness", self.nominal))
        return float(self._estimate(X[-1:], np.array([k_sn]))[0])

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        require_signals(signals, self.required_signals, "anne")
        check_magnitudes(signals, self.required_signals, "anne")
        y = np.asarray(signals["force"], dtype=float)
        u = np.asarray(signals["command"], dtype=float)
        N = y.shape[0]
        k_sn = np.asarray(signals.get("nominal_stiffness", np.full(N, self.nominal)), dtype=float)
        out = np.full(N, self._initial)
        first = self.model.windows(y[:0], u[:0])[1]  # samples before the first full window
        # in blocks of windows, so the (rows, inputs) matrices stay in cache and memory stays bounded
        for lo in range(first, N, _BLOCK):
            hi = min(N, lo + _BLOCK)
            X, _ = self.model.windows(y[lo - first : hi], u[lo - first : hi])
            out[lo:hi] = self._estimate(X, k_sn[lo:hi])
        k_lo, k_hi = float(self.model.k_t.min()), float(self.model.k_t.max())
        outside = ((k_sn < k_lo) | (k_sn > k_hi)).astype(float)
        return EstimatorTrace(self.name, out, {"extrapolated": outside})

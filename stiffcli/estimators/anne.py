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
from stiffcli.estimators import torchfile
from stiffcli.estimators.base import MAX_MAGNITUDE, EstimatorTrace, check_magnitudes, require_signals
from stiffcli.model.params import MAX_STIFFNESS

__all__ = [
    "AnneNetwork",
    "AnneModel",
    "AnneParams",
    "Anne",
    "input_windows",
    "fuse",
    "MODEL_FORMAT",
    "MAX_HIDDEN",
    "MAX_LAGS",
    "MAX_MEMBERS",
    "MAX_STRIDE",
    "REPRESENTATIONS",
    "window_start",
]

MODEL_FORMAT = "stiffcli-anne"
MODEL_VERSION = 2  # 2: several networks (members) per K_T; version 1 files (one each) still load

# bounds of a model file (AnneModel.check), and of train-anne's options
MAX_LAGS = 1000  # force and command terms per window
MAX_STRIDE = 10_000  # samples per force change (with MAX_LAGS, windows of at most 1e7 samples)
MAX_NETWORKS = 1000  # as [anne] neighbours
MAX_HIDDEN = 10_000  # neurons per network
MAX_MEMBERS = 100  # networks per K_T
REPRESENTATIONS = ("scaled", "means", "diff", "thesis")  # input windows (input_windows)
_NO_COMMAND = 1e-12  # m/s^2: the command scale of a window without any command (its inputs are then 0)
MAX_OUTPUT = 1e12  # N/m: the largest estimate a network may give (tanh bounds its hidden layer)


@dataclass(frozen=True)
class AnneNetwork:
    """One network: tanh hidden layer, linear output, with its input and output scaling; ``member``
    numbers the networks trained for one K_T (from different initial weights), whose mean is ANN<K_T>."""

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
    member: int = 0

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

    def __post_init__(self) -> None:
        self.check()

    @property
    def k_t(self) -> np.ndarray:
        """The training nominal stiffnesses K_T [N/m], ascending, each once."""
        return np.unique([n.k_t for n in self.networks])

    @property
    def members(self) -> int:
        """Networks per K_T (every K_T has as many)."""
        return len(self.networks) // len(self.k_t)

    def banks(self) -> list[list[AnneNetwork]]:
        """The networks of each K_T (in the order of ``k_t``), by member."""
        return [sorted((n for n in self.networks if n.k_t == k), key=lambda n: n.member) for k in self.k_t]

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
                    "member": n.member,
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
        if not Path(path).is_file():
            raise ModelFileError(f"ANNE model not found: {path}; train one with stiffcli train-anne")
        try:
            data = torchfile.load(path)
            meta = json.loads(data["meta"])
            tensors = data["tensors"]
        except Exception as err:  # zipfile, pickle and json raise many kinds on a damaged file
            raise _unreadable(path, err) from err
        if not (isinstance(meta, dict) and isinstance(tensors, dict)) or meta.get("format") != MODEL_FORMAT:
            raise ModelFileError(f"{path} is not a stiffcli ANNE model")
        try:
            version = _whole("version", meta.get("version", 0), 0, 10**6)
            model = None if version > MODEL_VERSION else _from_file(cls, meta, tensors)
        except ModelFileError as err:
            raise ModelFileError(f"{path}: {err}") from None
        if model is None:
            raise ModelFileError(f"{path} was written by a newer stiffcli (model version {version})")
        return model

    def check(self) -> None:
        """Raise ModelFileError naming the first entry that makes the model unusable: its sizes
        (lags, stride, networks, hidden neurons) out of bounds, inconsistent shapes, a NaN or
        infinite number, x_std or y_std not positive, two networks for one K_T and member, or K_T
        with different numbers of members."""
        for name, value, high in (("lags_y", self.lags_y, MAX_LAGS), ("lags_u", self.lags_u, MAX_LAGS)):
            _whole(name, value, 1, high)
        _whole("stride", self.stride, 1, MAX_STRIDE)
        if self.representation not in REPRESENTATIONS:
            raise ModelFileError(
                f"representation must be 'scaled', 'means', 'diff' or 'thesis', got {self.representation!r}"
            )
        if self.representation == "thesis" and self.stride != 1:
            raise ModelFileError(f"the thesis representation takes stride 1, got {self.stride}")
        r = self.k_s_range
        if not (isinstance(r, tuple) and len(r) == 2 and all(map(_number, r)) and 0 <= r[0] <= r[1] <= MAX_STIFFNESS):
            raise ModelFileError(f"k_s_range must be two stiffnesses 0 <= low <= high [N/m], got {self.k_s_range!r}")
        if not isinstance(self.info, dict):
            raise ModelFileError(f"info must be a table, got {self.info!r:.60}")
        if not self.networks:
            raise ModelFileError("the model has no networks")
        if len(self.networks) > MAX_NETWORKS:
            raise ModelFileError(f"the model has {len(self.networks)} networks, more than the {MAX_NETWORKS} allowed")
        n_in = input_size(self.lags_y, self.lags_u, self.representation)
        for j, n in enumerate(self.networks):
            _check_network(j, n, n_in, f"for lags_y = {self.lags_y} and lags_u = {self.lags_u}")
        _check_members(self.networks)


_ARRAYS = ("W1", "b1", "W2", "x_mean", "x_std")
_SCALARS = ("b2", "y_mean", "y_std")


def _unreadable(path: Path, err: Exception) -> ModelFileError:
    """The error for a file that is not even a torch file of tensors. One whose pickle names a
    Python object (which torch.load would call, or with weights_only=True refuse in a text that
    suggests weights_only=False) is said not to be a model, and not to have been loaded."""
    if isinstance(err, torchfile.UnsafeFileError) and str(err).startswith("refused global "):
        return ModelFileError(
            f"{path} is not a stiffcli ANNE model and was not loaded: it refers to the Python object "
            f"{str(err).removeprefix('refused global ')}, which a model file never does (it holds only tensors and "
            "text); do not open it with torch.load(weights_only=False)"
        )
    return ModelFileError(f"{path} is not a readable stiffcli ANNE model ({type(err).__name__}: {err})")


def _from_file(cls: type[AnneModel], meta: dict[str, Any], tensors: dict[str, Any]) -> AnneModel:
    """The model of a file's metadata and tensors, every value checked (``AnneModel.check``)."""
    entries = meta.get("networks")
    if not isinstance(entries, list) or not all(isinstance(n, dict) for n in entries):
        raise ModelFileError("networks must be a list of tables")
    if len(entries) > MAX_NETWORKS:
        raise ModelFileError(f"the model has {len(entries)} networks, more than the {MAX_NETWORKS} allowed")
    networks = []
    for j, n in enumerate(entries):
        k_t = n.get("k_t")
        if not (_number(k_t) and 0 < k_t <= MAX_STIFFNESS):
            raise ModelFileError(f"network {j}: K_T must be a stiffness in (0, {MAX_STIFFNESS:g}] N/m, got {k_t!r}")
        where = f"network {j} (K_T = {k_t:g} N/m)"
        values: dict[str, Any] = {key: _float_array(tensors.get(f"{j}.{key}"), f"{where}: {key}") for key in _ARRAYS}
        for key in _SCALARS:
            if not _number(n.get(key)):
                kind = "a positive finite number" if key == "y_std" else "a finite number"
                raise ModelFileError(f"{where}: {key} must be {kind}, got {n.get(key)!r}")
            values[key] = float(n[key])
        values.update(train_rmse=_num(n.get("train_rmse")), val_rmse=_num(n.get("val_rmse")))
        values["member"] = n.get("member", 0)  # a version 1 file: one network per K_T
        networks.append(AnneNetwork(k_t=float(k_t), **values))
    k_s_range = meta.get("k_s_range")
    fields: dict[str, Any] = {  # as the file has them: AnneModel.check judges them
        "lags_y": meta.get("lags_y"),
        "lags_u": meta.get("lags_u"),
        "representation": meta.get("representation"),
        "stride": meta.get("stride", 1),
        "k_s_range": tuple(k_s_range) if isinstance(k_s_range, list) else k_s_range,
        "stiffcli_version": str(meta.get("stiffcli_version", "")),
        "info": meta.get("info", {}),
    }
    return cls(networks=tuple(networks), **fields)


def _check_members(networks: tuple[AnneNetwork, ...]) -> None:
    """Raise ModelFileError unless each network has its own (K_T, member) and every K_T as many members."""
    seen: dict[float, set[int]] = {}
    for j, n in enumerate(networks):
        _whole(f"network {j}: member", n.member, 0, MAX_MEMBERS - 1)
        if n.member in seen.setdefault(n.k_t, set()):
            extra = f" (member {n.member})" if n.member else ""
            raise ModelFileError(f"two networks for K_T = {n.k_t:g} N/m{extra}")
        seen[n.k_t].add(n.member)
    counts = {k: len(m) for k, m in seen.items()}
    if len(set(counts.values())) > 1:
        listed = ", ".join(f"{c} for K_T = {k:g} N/m" for k, c in sorted(counts.items()))
        raise ModelFileError(f"every K_T must have as many networks: {listed}")


def _check_network(j: int, n: AnneNetwork, n_in: int, lags: str) -> None:
    """Raise ModelFileError unless network ``j`` takes ``n_in`` inputs, its numbers are finite, its
    scales positive and its output bounded (``MAX_OUTPUT``)."""
    if not (_number(n.k_t) and 0 < n.k_t <= MAX_STIFFNESS):
        raise ModelFileError(f"network {j}: K_T must be a stiffness in (0, {MAX_STIFFNESS:g}] N/m, got {n.k_t!r}")
    where = f"network {j} (K_T = {n.k_t:g} N/m)"
    hidden = n.W1.shape[0] if n.W1.ndim == 2 else 0
    if hidden > MAX_HIDDEN:
        raise ModelFileError(f"{where}: a hidden layer of {hidden} neurons, more than the {MAX_HIDDEN} allowed")
    if n.W1.ndim != 2 or n.W1.shape[1] != n_in or hidden < 1:
        raise ModelFileError(f"{where}: W1 has shape {n.W1.shape}; expected (hidden, {n_in}) {lags}")
    for key, shape in (("b1", (hidden,)), ("W2", (hidden,)), ("x_mean", (n_in,)), ("x_std", (n_in,))):
        if getattr(n, key).shape != shape:
            raise ModelFileError(f"{where}: {key} has shape {getattr(n, key).shape}; expected {shape}")
    for key in _ARRAYS:
        bad = int(np.count_nonzero(~np.isfinite(getattr(n, key))))
        if bad:
            raise ModelFileError(f"{where}: {key} holds {bad} NaN or infinite value(s); the file is damaged")
    if np.any(n.x_std <= 0):
        i = int(np.argmax(n.x_std <= 0))
        raise ModelFileError(f"{where}: x_std must be positive, got {n.x_std[i]:g} at input {i}")
    for key in ("b2", "y_mean"):
        if not _number(getattr(n, key)):
            raise ModelFileError(f"{where}: {key} must be a finite number, got {getattr(n, key)!r}")
    if not (_number(n.y_std) and n.y_std > 0):
        raise ModelFileError(f"{where}: y_std must be a positive finite number, got {n.y_std!r}")
    with np.errstate(all="ignore"):
        W1s = n.W1 / n.x_std
        folded = np.isfinite(W1s).all() and np.isfinite(n.b1 - W1s @ n.x_mean).all()
        reach = abs(n.y_mean) + n.y_std * (abs(n.b2) + float(np.abs(n.W2).sum()))
    if not folded:
        raise ModelFileError(f"{where}: W1 / x_std overflows; the file is damaged")
    if not reach <= MAX_OUTPUT:  # |tanh| <= 1 bounds what the output layer can give
        raise ModelFileError(f"{where} can output up to {reach:.3g} N/m, beyond {MAX_OUTPUT:g}: the file is damaged")


def _whole(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ModelFileError(f"{name} must be a whole number in [{low}, {high}], got {value!r}")
    return int(value)


def _number(value: Any) -> bool:
    """A finite int or float (not a bool, not a string)."""
    return isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and math.isfinite(value)


def _float_array(value: Any, what: str) -> np.ndarray:
    """A tensor of the model file as float64 (the file holds float64 tensors; anything else is damage)."""
    if value is None:
        raise ModelFileError(f"{what} is missing")
    if not (isinstance(value, np.ndarray) and value.dtype == np.float64):
        raise ModelFileError(f"{what} is not a float64 tensor ({getattr(value, 'dtype', type(value).__name__)})")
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
    - "means": as "diff", but the force changes are between the means of consecutive S-sample blocks,
      [mean(y_k .. y_{k-S+1}) - mean(y_{k-S} .. y_{k-2S+1}), ...]: averaging S samples divides the
      sensor noise of each change by sqrt(S), where "diff" keeps the noise of two single samples.
    - "scaled": the "means" window divided by the root mean square r of its command means. The force
      is the plant's linear response to the command (y'' + K_D y' = K_s u), so the scaled force changes
      are about K_s times a pattern of the scaled commands whatever the excitation's size: the
      network reads K_s from one scale instead of dividing two magnitudes that each span decades.
    """
    y = np.asarray(force, dtype=float)
    u = np.asarray(command, dtype=float)
    n = y.shape[0]
    S = int(stride)
    first = window_start(lags_y, lags_u, representation, S)
    if n <= first:
        return np.empty((0, lags_y + lags_u)), first
    if representation == "thesis":
        Y = sliding_window_view(y, lags_y)[first - lags_y + 1 :, ::-1]
        U = sliding_window_view(u, lags_u)[first - lags_u : n - lags_u, ::-1]
        return np.concatenate([Y, U], axis=1), first
    k = np.arange(first, n)[:, None]
    if representation in ("means", "scaled"):
        y_means = sliding_window_view(y, S).mean(axis=1)  # y_means[j] = mean(y_j .. y_{j+S-1})
        ends = k - S + 1 - S * np.arange(lags_y + 1)  # the first sample of blocks 0 .. lags_y
        Y = y_means[ends[:, :-1]] - y_means[ends[:, 1:]]
    else:
        Y = y[k - S * np.arange(lags_y)] - y[k - S * np.arange(1, lags_y + 1)]
    means = sliding_window_view(u, S).mean(axis=1)  # means[j] = mean(u_j .. u_{j+S-1})
    U = means[k - S * np.arange(1, lags_u + 1)]
    if representation == "scaled":
        r = np.sqrt(np.mean(U**2, axis=1, keepdims=True)) + _NO_COMMAND
        return np.concatenate([Y / r, U / r], axis=1), first
    return np.concatenate([Y, U], axis=1), first


def window_start(lags_y: int, lags_u: int, representation: str, stride: int) -> int:
    """The index of the first sample with a full input window (the samples before it are its history)."""
    if representation == "thesis":
        return max(lags_y - 1, lags_u)
    if representation in ("means", "scaled"):
        return max((lags_y + 1) * stride - 1, lags_u * stride)
    return stride * max(lags_y, lags_u)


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
    """ANNE over one task axis; needs ``force`` and ``command`` (and uses ``nominal_stiffness``).

    ``run`` gives, beside the estimate, per sample: ``extrapolated`` (1 where K_sn lies outside the
    trained K_T range, so fusion extrapolates, else 0) and ``spread`` (the standard deviation of the
    estimates of the bank's members [N/m], each member fused on its own; NaN before the first full
    window and for a bank of one network per K_T).
    """

    name = "anne"
    required_signals: tuple[str, ...] = ("force", "command")

    def __init__(self, params: AnneParams, model: AnneModel, nominal_stiffness: float) -> None:
        self.params, self.model = params, model
        self.nominal = float(nominal_stiffness)
        self._initial = self.nominal if params.initial_estimate is None else float(params.initial_estimate)
        self.reset()

    def reset(self) -> None:
        m = self.model
        size = window_start(m.lags_y, m.lags_u, m.representation, m.stride) + 1
        self._y: list[float] = []
        self._u: list[float] = []
        self._size = size

    def _estimate(self, X: np.ndarray, k_sn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The estimate per window, the mean of the members' fused estimates, and their spread (the
        members' standard deviation, NaN for a bank of one network per K_T) [N/m]."""
        # only the networks that fusion uses for some K_sn of the log are evaluated (the others stay NaN)
        k_t, banks = self.model.k_t, self.model.banks()
        n = min(self.params.neighbours, k_t.shape[0])
        used = np.zeros(k_t.shape[0], dtype=bool)
        for value in np.unique(k_sn):
            used[np.argsort(np.abs(k_t - value), kind="stable")[:n]] = True
        fused = np.empty((self.model.members, X.shape[0]))
        for m in range(fused.shape[0]):
            per_net = np.full((X.shape[0], k_t.shape[0]), np.nan)
            for j in np.flatnonzero(used):
                per_net[:, j] = banks[j][m].predict(X)
            fused[m] = fuse(k_t, per_net, k_sn, order=self.params.order, neighbours=self.params.neighbours)
        if fused.shape[0] == 1:
            return fused[0], np.full(X.shape[0], np.nan)
        return fused.mean(axis=0), fused.std(axis=0, ddof=1)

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
        return float(self._estimate(X[-1:], np.array([k_sn]))[0][0])

    def run(self, signals: Mapping[str, np.ndarray]) -> EstimatorTrace:
        require_signals(signals, self.required_signals, "anne")
        check_magnitudes(signals, self.required_signals, "anne")
        y = np.asarray(signals["force"], dtype=float)
        u = np.asarray(signals["command"], dtype=float)
        N = y.shape[0]
        k_sn = np.asarray(signals.get("nominal_stiffness", np.full(N, self.nominal)), dtype=float)
        out = np.full(N, self._initial)
        spread = np.full(N, np.nan)  # no spread before the first full window
        first = self.model.windows(y[:0], u[:0])[1]  # samples before the first full window
        # in blocks of windows, so the (rows, inputs) matrices stay in cache and memory stays bounded
        for lo in range(first, N, _BLOCK):
            hi = min(N, lo + _BLOCK)
            X, _ = self.model.windows(y[lo - first : hi], u[lo - first : hi])
            out[lo:hi], spread[lo:hi] = self._estimate(X, k_sn[lo:hi])
        k_lo, k_hi = float(self.model.k_t.min()), float(self.model.k_t.max())
        outside = ((k_sn < k_lo) | (k_sn > k_hi)).astype(float)
        return EstimatorTrace(self.name, out, {"extrapolated": outside, "spread": spread})

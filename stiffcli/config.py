"""Configuration: TOML tables, the resolved ``Config`` of a run, and the one resolver that layers
them.

Precedence, lowest first (docs/configuration.md): built-in defaults (thesis Tables 7.1/7.2), an
MCAP log's metadata record, the log's sidecar ``<log stem>.toml`` (written by ``stiffcli
simulate``), the file given with ``-c``, and the command line (``--signal``, ``--axis``,
``--time``, ``--resample``, ``--model``). ``Resolver`` reads each file once.
"""

from __future__ import annotations

import collections.abc
import functools
import json
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar

from stiffcli.errors import ConfigError, check_range, did_you_mean
from stiffcli.estimators import registry
from stiffcli.estimators.anne import AnneParams
from stiffcli.estimators.base import Estimator
from stiffcli.estimators.registry import PARAMETER_TABLES
from stiffcli.io import AXES, CANONICAL_SIGNALS, LogOptions, sidecar_path
from stiffcli.io.options import number as _number
from stiffcli.io.options import toml_key as _toml_key
from stiffcli.model.params import ModelParams

__all__ = [
    "AXES",
    "CANONICAL_SIGNALS",
    "ClusterOptions",
    "CommandLine",
    "Config",
    "ContactParams",
    "LogOptions",
    "Reading",
    "PICTURE_FORMATS",
    "PlotOptions",
    "Resolver",
    "UserConfig",
    "cluster_options",
    "config_from_tables",
    "dump_toml",
    "load_toml",
    "merge_tables",
]

# Tables a config may hold; [simulate] describes how a log was made and is kept for provenance;
# [cluster] says where compare runs its logs, not how a log is estimated.
_TABLES = ("model", *PARAMETER_TABLES, "contact", "signals", "log", "plots", "simulate", "cluster")

PICTURE_FORMATS = ("png", "pdf", "svg")


@dataclass(frozen=True)
class PlotOptions:
    """How the pictures are written, the ``[plots]`` table (``-c`` only) and ``--plot-format``,
    ``--dpi``.

    Attributes:
        formats: the formats each picture is written in, each once, from ``PICTURE_FORMATS``
            (``stiffness.png``, ``stiffness.pdf``, ...).
        dpi: dots per inch of the raster format (PNG), 20 to 1200; None: each picture's own
            (130 for stiffness.png, 110 for compare's).

    Raises:
        ConfigError: for an unknown format, none, one given twice, or a dpi out of range.
    """

    TABLE: ClassVar[str] = "plots"

    formats: tuple[str, ...] = ("png",)
    dpi: int | None = None

    def __post_init__(self) -> None:
        for fmt in self.formats:
            if fmt not in PICTURE_FORMATS:
                raise ConfigError(
                    f"[plots] format: unknown picture format {fmt!r}{did_you_mean(fmt, PICTURE_FORMATS)}; "
                    f"use {', '.join(PICTURE_FORMATS[:-1])} or {PICTURE_FORMATS[-1]}"
                )
        if not self.formats or len(set(self.formats)) != len(self.formats):
            raise ConfigError(
                f'[plots] format must name each format once, e.g. ["png", "pdf"], got {list(self.formats)!r}'
            )
        if self.dpi is not None:
            if isinstance(self.dpi, bool) or not isinstance(self.dpi, int):
                raise ConfigError(f"[plots] dpi must be a whole number, got {self.dpi!r}")
            check_range("[plots] dpi", self.dpi, 20, 1200, "dots per inch")

    @classmethod
    def resolve(
        cls, user: UserConfig, *, formats: tuple[str, ...] | None = None, dpi: int | None = None
    ) -> PlotOptions:
        """The ``[plots]`` table of the ``-c`` file under the command line's ``--plot-format`` and
        ``--dpi`` (None: not given).

        Raises:
            ConfigError: naming the bad key.
        """
        table = dict(user.tables.get(cls.TABLE, {}))
        known = ("format", "dpi")
        for key in table:
            if key not in known:
                raise ConfigError(f"unknown key {key!r} in [plots]{did_you_mean(key, known)}; known keys: format, dpi")
        given = table.get("format", ["png"])
        if isinstance(given, str):
            given = [given]
        if not isinstance(given, list) or not all(isinstance(f, str) for f in given):
            raise ConfigError(f'[plots] format must be a list of formats such as ["png", "pdf"], got {given!r}')
        return cls(
            formats=formats if formats is not None else tuple(given),
            dpi=dpi if dpi is not None else table.get("dpi"),
        )


@dataclass(frozen=True)
class ContactParams:
    """How contact is found and how force and position relate, the ``[contact]`` table.

    Attributes:
        enter: |force - free-space force| [N] above which a contact episode starts (reporting).
        exit: ... below which it ends, at most ``enter`` (the hysteresis).
        min_duration: episodes shorter than this [s] are ignored.
        force_sign: +1 when the force grows as the position goes into the object (F = K (X - X0)),
            -1 for the reaction on the tool (F = -K (X - X0)); 0 finds it from the log. Only the
            position-based estimators (rls, rls-joint) depend on it.
    """

    TABLE: ClassVar[str] = "contact"

    enter: float = 0.5
    exit: float = 0.25
    min_duration: float = 0.05
    force_sign: int = 0

    def __post_init__(self) -> None:
        check_range("[contact] enter", self.enter, 0.0, 1e6, "N", open_low=True)
        check_range("[contact] exit", self.exit, 0.0, 1e6, "N")
        if self.exit > self.enter:
            raise ConfigError(f"[contact] exit must not exceed enter ({self.enter!r} N), got {self.exit!r}")
        check_range("[contact] min_duration", self.min_duration, 0.0, 3600.0, "s")
        if self.force_sign not in (-1, 0, 1) or isinstance(self.force_sign, bool):
            raise ConfigError(
                f"[contact] force_sign must be -1, 0 or 1 (0: found from the log), got {self.force_sign!r}"
            )
        for key in ("enter", "exit", "min_duration"):
            object.__setattr__(self, key, float(getattr(self, key)))


@dataclass(frozen=True)
class Config:
    """The resolved configuration of one estimation run.

    Attributes:
        model: the controller's parameters ([model]).
        params: per estimator table (``PARAMETER_TABLES``: coba, coba-window, asba, rls, anne) its
            parameters; a table not given has its defaults.
        signals: the signal map ([signals]); log: how the log is read ([log]).
        sources: the files the values came from, lowest precedence first.
        contact: how contact is found, and the sign of force against position ([contact]).
        model_given: whether any layer gave a [model] value (else the model is all built-in defaults).
    """

    model: ModelParams = field(default_factory=ModelParams)
    params: Mapping[str, Any] = field(default_factory=dict)
    signals: Mapping[str, str] = field(default_factory=dict)
    log: LogOptions = field(default_factory=LogOptions)
    sources: tuple[str, ...] = ()
    contact: ContactParams = field(default_factory=ContactParams)
    model_given: bool = field(default=False, compare=False)

    def __post_init__(self) -> None:
        for table in self.params:
            if table not in PARAMETER_TABLES:
                raise ConfigError(f"no estimator table [{_toml_key(table)}]; tables: {', '.join(PARAMETER_TABLES)}")
        full = {t: self.params.get(t) or cls() for t, cls in PARAMETER_TABLES.items()}
        for table, value in full.items():
            if not isinstance(value, PARAMETER_TABLES[table]):
                raise ConfigError(f"[{table}] must be {PARAMETER_TABLES[table].__name__}, got {type(value).__name__}")
        object.__setattr__(self, "params", full)

    def of(self, table: str) -> Any:
        """The parameters of the estimator table ``table`` (a key of ``PARAMETER_TABLES``)."""
        return self.params[table]

    def with_params(self, table: str, params: Any) -> Config:
        """This config with the parameters of ``table`` replaced."""
        return replace(self, params={**self.params, table: params})

    def estimator(self, name: str) -> Estimator:
        """Build estimator ``name`` from its table and the model.

        Raises:
            ConfigError: for an unknown name (with the closest known one) or a missing ANNE model.
        """
        return registry.build(name, self.of(registry.spec(name).table), self.model)

    def starting_from(self, k0: float) -> Config:
        """Every estimator without an initial estimate of its own starts from ``k0`` [N/m] (the
        controller's K_sn)."""
        params = {
            t: replace(p, initial_estimate=k0) if getattr(p, "initial_estimate", 0.0) is None else p
            for t, p in self.params.items()
        }
        return replace(self, params=params)

    def tables(self) -> dict[str, dict[str, Any]]:
        """The configuration as TOML tables (what ``dump_toml`` writes)."""
        out: dict[str, dict[str, Any]] = {"model": _as_table(self.model)}
        out.update({table: _as_table(p) for table, p in self.params.items()})
        out["contact"] = _as_table(self.contact)
        if self.signals:
            out["signals"] = dict(self.signals)
        axis = self.log.axis if isinstance(self.log.axis, str) else list(self.log.axis)
        out["log"] = {"axis": axis, "time": self.log.time, "resample": self.log.resample}
        if self.log.offsets:
            out["log"]["offsets"] = dict(self.log.offsets)
        return out


def _as_table(params: Any) -> dict[str, Any]:
    """A parameter dataclass as a TOML table: tuples as lists, unset (None) keys left out."""
    out = {}
    for f in fields(params):
        value = getattr(params, f.name)
        if value is not None:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def load_toml(path: Path) -> dict[str, Any]:
    """Read a TOML config file.

    Raises:
        ConfigError: if the file is missing, unreadable, not valid TOML or nested too deeply.
    """
    import tomllib  # its parser compiles its patterns on import: a run without a TOML file needs none

    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as err:
        raise ConfigError(f"config file not found: {path}") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config file {path} is not valid TOML: {err}") from err
    except RecursionError as err:  # tomllib recurses once per nested array or inline table
        raise ConfigError(
            f"config file {path}: the TOML nests too deeply (arrays or inline tables inside each other); "
            "a stiffcli config needs at most two levels"
        ) from err
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read config file {path}: {err}") from err
    for name, value in data.items():
        if name not in _TABLES:
            raise ConfigError(f"{path}: unknown table [{_toml_key(name)}]{did_you_mean(name, _TABLES)}")
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: {name!r} must be a table ([{name}])")
    return data


def merge_tables(*layers: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Merge config tables key by key; later layers win. A key that sets what another does (an
    estimator table's ``ALTERNATIVE_KEYS``: [rls] memory_s and forgetting) replaces the other."""
    out: dict[str, dict[str, Any]] = {}
    for layer in layers:
        for table, values in layer.items():
            merged = out.setdefault(table, {})
            for pair in getattr(PARAMETER_TABLES.get(table), "ALTERNATIVE_KEYS", ()):
                for key, other in (pair, pair[::-1]):
                    if key in values and other not in values:
                        merged.pop(other, None)
            merged.update(values)
    return out


def _numbers(table: str, key: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise ConfigError(f"[{table}] {key} must be a list of numbers, got {value!r}")
    return tuple(_number(table, key, v) for v in value)


def _kind(hint: Any) -> str:
    """The TOML kind of a parameter field, from its type: number, numbers, int, bool, string,
    table (a mapping of numbers) or axes (a name or a list of names)."""
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and len(args) == 1:
        return _kind(args[0])  # X | None: TOML has no None, so the key is an X
    if hint is bool:
        return "bool"
    if hint is int:
        return "int"
    if hint is str:
        return "string"
    if hint is float:
        return "number"
    origin = typing.get_origin(hint)
    if origin is tuple:
        return "numbers"
    if origin in (Mapping, dict, collections.abc.Mapping):
        return "table"
    if str in args:
        return "axes"
    raise TypeError(f"no TOML kind for {hint!r}")


@functools.cache
def _kinds(cls: type) -> dict[str, str]:
    """Field name -> TOML kind for a parameter dataclass."""
    hints = typing.get_type_hints(cls)
    return {f.name: _kind(hints[f.name]) for f in fields(cls)}


def _value(table: str, key: str, value: Any, kind: str) -> Any:
    if kind == "number":
        return _number(table, key, value)
    if kind == "numbers":
        return _numbers(table, key, value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"[{table}] {key} must be a whole number, got {value!r}")
        return value
    if kind == "table":
        if not isinstance(value, dict):
            raise ConfigError(f"[{table}] {key} must be a table, e.g. [{table}.{key}]")
        return {k: _number(f"{table}.{key}", _toml_key(k), v) for k, v in value.items()}
    if kind == "axes":  # a string, or a list of strings (LogOptions checks the names)
        if not (isinstance(value, str) or (isinstance(value, list) and all(isinstance(v, str) for v in value))):
            raise ConfigError(f'[{table}] {key} must be x, y, z or normal, or a list such as ["x", "y"], got {value!r}')
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"[{table}] {key} must be true or false, got {value!r}")
        return value
    if not isinstance(value, str):
        raise ConfigError(f"[{table}] {key} must be a string, got {value!r}")
    return value


def _build(cls: type, table: str, values: Mapping[str, Any]) -> Any:
    kinds = _kinds(cls)
    known = list(kinds)
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        if key not in kinds:
            raise ConfigError(
                f"unknown key {key!r} in [{table}]{did_you_mean(key, known)}; known keys: {', '.join(known)}"
            )
        kwargs[key] = _value(table, key, value, kinds[key])
    return cls(**kwargs)


def _signal_map(values: Mapping[str, Any]) -> dict[str, str]:
    signals: dict[str, str] = {}
    for key, value in values.items():
        if key not in CANONICAL_SIGNALS:
            raise ConfigError(
                f"unknown signal {key!r} in [signals]{did_you_mean(key, CANONICAL_SIGNALS)}; "
                f"signals are: {', '.join(CANONICAL_SIGNALS)}"
            )
        if not isinstance(value, str) or not value:
            raise ConfigError(f"[signals] {key} must be a column name, got {value!r}")
        signals[key] = value
    return signals


def config_from_tables(tables: Mapping[str, Mapping[str, Any]], sources: tuple[str, ...] = ()) -> Config:
    """Validate merged tables into a Config.

    Raises:
        ConfigError, ModelError: naming the bad key.
    """
    model = _build(ModelParams, "model", tables.get("model", {}))
    params = {table: _build(cls, table, tables.get(table, {})) for table, cls in PARAMETER_TABLES.items()}
    signals = _signal_map(tables.get("signals", {}))
    log = _build(LogOptions, "log", tables.get("log", {}))
    contact = _build(ContactParams, "contact", tables.get("contact", {}))
    return Config(
        model=model,
        params=params,
        signals=signals,
        log=log,
        sources=sources,
        contact=contact,
        model_given=bool(tables.get("model")),
    )


@dataclass(frozen=True)
class CommandLine:
    """What the command line says about a run: the top layer of the configuration.

    Attributes:
        signals: ``--signal NAME=PATH`` entries ([signals]).
        axis, time, resample: ``--axis``, ``--time``, ``--resample`` ([log]); None: not given.
        anne_model: ``--model`` ([anne] model).
    """

    signals: Mapping[str, str] = field(default_factory=dict)
    axis: str | None = None
    time: str | None = None
    resample: bool | None = None
    anne_model: Path | None = None

    def tables(self) -> dict[str, dict[str, Any]]:
        given = (("axis", self.axis), ("time", self.time), ("resample", self.resample))
        log = {k: v for k, v in given if v is not None}
        out: dict[str, dict[str, Any]] = {"signals": dict(self.signals), "log": log}
        if self.anne_model is not None:
            out[AnneParams.TABLE] = {"model": str(self.anne_model)}
        return out


@dataclass(frozen=True)
class UserConfig:
    """The file given with ``-c``, read once for every log of a command."""

    path: Path | None = None
    tables: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    @classmethod
    def load(cls, path: Path | None) -> UserConfig:
        """Raises ConfigError as ``load_toml`` does."""
        return cls(path, load_toml(path)) if path is not None else cls()


@dataclass(frozen=True)
class ClusterOptions:
    """Where ``compare`` runs its logs, the ``[cluster]`` table (docs/clusters.md).

    Attributes:
        scheduler: the address of a Dask distributed scheduler, ``tcp://HOST:PORT``; None: on this
            machine (``--jobs``).
        connect_timeout: how long to wait for the scheduler [s] before giving up.
    """

    scheduler: str | None = None
    connect_timeout: float = 10.0

    def __post_init__(self) -> None:
        check_range("[cluster] connect_timeout", self.connect_timeout, 0.0, 3600.0, "s", open_low=True)


def cluster_options(user: UserConfig, scheduler: str | None = None) -> ClusterOptions:
    """The ``[cluster]`` table of the user's file, with ``--scheduler`` (``scheduler``) over it.

    Raises:
        ConfigError: an unknown key or a bad value, naming it.
    """
    options = _build(ClusterOptions, "cluster", user.tables.get("cluster", {}))
    return replace(options, scheduler=scheduler) if scheduler is not None else options


@dataclass(frozen=True)
class Reading:
    """How a log is read: the signal map ([signals]) and the [log] options."""

    signals: Mapping[str, str]
    log: LogOptions


# the tables of the layers below the command line that configure the estimators (not the reading)
_ESTIMATION_TABLES = ("model", *PARAMETER_TABLES, "contact")


class Resolver:
    """The configuration of one log, from (the log, the user's file, the command line).

    ``reading`` is what the log is read with: the sidecar's, the user's and the command line's
    [signals] and [log]. ``config(meta, meta_sources)``, once the log is read, adds the model and
    estimator tables of the log's own metadata record (``meta``) under the sidecar's. The sidecar
    is read once, here.

    Raises:
        ConfigError: a sidecar or option that is not valid.
    """

    def __init__(self, log: Path, user: UserConfig, cli: CommandLine) -> None:
        side = sidecar_path(log) if log.exists() else None
        self.sidecar = side if side is not None and side.is_file() and side != log else None
        self.side_tables: dict[str, Any] = load_toml(self.sidecar) if self.sidecar is not None else {}
        self.user, self.cli = user, cli
        layers = [{k: v for k, v in t.items() if k in ("signals", "log")} for t in (self.side_tables, user.tables)]
        cli_tables = cli.tables()
        read = config_from_tables(merge_tables(*layers, {"signals": cli_tables["signals"], "log": cli_tables["log"]}))
        self.reading = Reading(signals=read.signals, log=read.log)

    def meta(self, record: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
        """The tables that came with the log: its metadata record's, under its sidecar's."""
        return merge_tables(record, self.side_tables)

    def config(self, meta: Mapping[str, Mapping[str, Any]], meta_sources: tuple[str, ...]) -> Config:
        """The resolved Config of the log whose own tables are ``meta`` (see ``meta``)."""
        own = {k: v for k, v in meta.items() if k in _ESTIMATION_TABLES}
        cli = self.cli.tables()
        tables = merge_tables(own, self.user.tables, {k: v for k, v in cli.items() if k != "log"})
        sources = meta_sources + ((str(self.user.path),) if self.user.path is not None else ())
        config = config_from_tables(tables, sources)
        return replace(config, signals=self.reading.signals, log=self.reading.log)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # JSON string escapes are valid TOML escapes
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def dump_toml(tables: Mapping[str, Mapping[str, Any]], header: str = "") -> str:
    """Write flat tables of numbers, strings, booleans and lists as TOML text."""
    lines = [f"# {line}" for line in header.splitlines()] + ([""] if header else [])
    for table, values in tables.items():
        lines.append(f"[{table}]")
        for key, value in values.items():
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)

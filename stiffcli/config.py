"""Configuration: TOML files with [model], [coba] and [signals] tables.

Precedence, lowest first: built-in defaults (thesis Tables 7.1/7.2), the log's sidecar
``<log stem>.toml`` (written by ``stiffcli simulate``), the file given with ``-c``, and
``--signal`` options on the command line.
"""

from __future__ import annotations

import difflib
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from stiffcli.errors import ConfigError
from stiffcli.estimators.anne import AnneParams
from stiffcli.estimators.asba import AsbaParams
from stiffcli.estimators.coba import CobaParams
from stiffcli.estimators.coba_window import CobaWindowParams
from stiffcli.estimators.rls import RlsParams
from stiffcli.io import AXES, CANONICAL_SIGNALS, LogOptions
from stiffcli.io.options import number as _number
from stiffcli.io.options import toml_key as _toml_key
from stiffcli.model.params import ModelParams

__all__ = [
    "AXES",
    "CANONICAL_SIGNALS",
    "Config",
    "LogOptions",
    "config_from_tables",
    "dump_toml",
    "load_toml",
    "merge_tables",
    "with_signals",
]

# Tables a config may hold; [simulate] describes how a log was made and is kept for provenance.
_TABLES = ("model", "coba", "coba-window", "asba", "rls", "anne", "signals", "log", "simulate")


@dataclass(frozen=True)
class Config:
    """The resolved configuration of one estimation run."""

    model: ModelParams = field(default_factory=ModelParams)
    coba: CobaParams = field(default_factory=CobaParams)
    coba_window: CobaWindowParams = field(default_factory=CobaWindowParams)
    asba: AsbaParams = field(default_factory=AsbaParams)
    rls: RlsParams = field(default_factory=RlsParams)
    anne: AnneParams = field(default_factory=AnneParams)
    signals: Mapping[str, str] = field(default_factory=dict)
    log: LogOptions = field(default_factory=LogOptions)
    sources: tuple[str, ...] = ()

    def tables(self) -> dict[str, dict[str, Any]]:
        """The configuration as TOML tables (what ``dump_toml`` writes)."""
        out: dict[str, dict[str, Any]] = {
            "model": _as_table(self.model),
            "coba": _as_table(self.coba),
            "coba-window": _as_table(self.coba_window),
            "asba": _as_table(self.asba),
            "rls": _as_table(self.rls),
            "anne": _as_table(self.anne),
        }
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
        ConfigError: if the file is missing, unreadable or not valid TOML.
    """
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as err:
        raise ConfigError(f"config file not found: {path}") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config file {path} is not valid TOML: {err}") from err
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read config file {path}: {err}") from err
    for name, value in data.items():
        if name not in _TABLES:
            raise ConfigError(f"{path}: unknown table [{_toml_key(name)}]{_suggest(name, _TABLES)}")
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: {name!r} must be a table ([{name}])")
    return data


def merge_tables(*layers: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Merge config tables key by key; later layers win."""
    out: dict[str, dict[str, Any]] = {}
    for layer in layers:
        for table, values in layer.items():
            out.setdefault(table, {}).update(values)
    return out


def _suggest(word: str, choices: tuple[str, ...] | list[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _numbers(table: str, key: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise ConfigError(f"[{table}] {key} must be a list of numbers, got {value!r}")
    return tuple(_number(table, key, v) for v in value)


def _build(cls: type, table: str, values: Mapping[str, Any], kinds: Mapping[str, str]) -> Any:
    known = [f.name for f in fields(cls)]
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        if key not in known:
            raise ConfigError(f"unknown key {key!r} in [{table}]{_suggest(key, known)}; known keys: {', '.join(known)}")
        kind = kinds.get(key, "number")
        if kind == "number":
            kwargs[key] = _number(table, key, value)
        elif kind == "numbers":
            kwargs[key] = _numbers(table, key, value)
        elif kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"[{table}] {key} must be a whole number, got {value!r}")
            kwargs[key] = value
        elif kind == "table":
            if not isinstance(value, dict):
                raise ConfigError(f"[{table}] {key} must be a table, e.g. [{table}.{key}]")
            kwargs[key] = {k: _number(f"{table}.{key}", _toml_key(k), v) for k, v in value.items()}
        elif kind == "axes":  # a string, or a list of strings (LogOptions checks the names)
            if not (isinstance(value, str) or (isinstance(value, list) and all(isinstance(v, str) for v in value))):
                raise ConfigError(f'[{table}] {key} must be x, y or z, or a list such as ["x", "y"], got {value!r}')
            kwargs[key] = value
        elif kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"[{table}] {key} must be true or false, got {value!r}")
            kwargs[key] = value
        else:  # string
            if not isinstance(value, str):
                raise ConfigError(f"[{table}] {key} must be a string, got {value!r}")
            kwargs[key] = value
    return cls(**kwargs)


_MODEL_KINDS = {"q_noise": "numbers", "delay": "int"}
_COBA_KINDS = {"candidates": "numbers", "gains": "numbers", "compensate": "bool", "initial_state": "string"}
_LOG_KINDS = {"axis": "axes", "time": "string", "offsets": "table", "resample": "bool"}
_ASBA_KINDS = {
    "candidates": "numbers",
    "w": "int",
    "w2": "int",
    "t_lse": "int",
    "t_u": "int",
    "t_o": "int",
    "cache": "bool",
}


def config_from_tables(tables: Mapping[str, Mapping[str, Any]], sources: tuple[str, ...] = ()) -> Config:
    """Validate merged tables into a Config.

    Raises:
        ConfigError, ModelError: naming the bad key.
    """
    model = _build(ModelParams, "model", tables.get("model", {}), _MODEL_KINDS)
    coba = _build(CobaParams, "coba", tables.get("coba", {}), _COBA_KINDS)
    coba_window = _build(CobaWindowParams, "coba-window", tables.get("coba-window", {}), {})
    asba = _build(AsbaParams, "asba", tables.get("asba", {}), _ASBA_KINDS)
    rls = _build(RlsParams, "rls", tables.get("rls", {}), {})
    anne = _build(AnneParams, "anne", tables.get("anne", {}), {"model": "string", "order": "int", "neighbours": "int"})
    signals: dict[str, str] = {}
    for key, value in tables.get("signals", {}).items():
        if key not in CANONICAL_SIGNALS:
            raise ConfigError(
                f"unknown signal {key!r} in [signals]{_suggest(key, CANONICAL_SIGNALS)}; "
                f"signals are: {', '.join(CANONICAL_SIGNALS)}"
            )
        if not isinstance(value, str) or not value:
            raise ConfigError(f"[signals] {key} must be a column name, got {value!r}")
        signals[key] = value
    log = _build(LogOptions, "log", tables.get("log", {}), _LOG_KINDS)
    return Config(
        model=model,
        coba=coba,
        coba_window=coba_window,
        asba=asba,
        rls=rls,
        anne=anne,
        signals=signals,
        log=log,
        sources=sources,
    )


def with_signals(config: Config, overrides: Mapping[str, str]) -> Config:
    """Return config with signal-map entries replaced by ``overrides``."""
    return replace(config, signals={**config.signals, **overrides})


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

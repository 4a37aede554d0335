"""TOML configs: loading, validation with suggestions, precedence and the writer round trip."""

from __future__ import annotations

import re
import tomllib
from dataclasses import fields
from pathlib import Path

import pytest

from stiffcli.config import (
    CANONICAL_SIGNALS,
    CommandLine,
    Config,
    LogOptions,
    Resolver,
    UserConfig,
    _kinds,
    config_from_tables,
    dump_toml,
    load_toml,
    merge_tables,
)
from stiffcli.errors import ConfigError, ModelError, StiffcliError
from stiffcli.estimators.asba import AsbaParams
from stiffcli.estimators.coba import CobaParams
from stiffcli.estimators.registry import PARAMETER_TABLES
from stiffcli.model.params import ModelParams


def _toml(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _build(tmp_path, text):
    return config_from_tables(load_toml(_toml(tmp_path, text)))


def test_load_toml_reads_tables(tmp_path):
    path = _toml(tmp_path, '[model]\nts = 0.002\n[coba]\ngains = [0.002, 0.0]\n[signals]\nforce = "Fz"\n')
    assert load_toml(path) == {"model": {"ts": 0.002}, "coba": {"gains": [0.002, 0.0]}, "signals": {"force": "Fz"}}


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="config file not found: .*nope.toml"):
        load_toml(tmp_path / "nope.toml")


def test_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match=r"is not valid TOML: .*line 2"):
        load_toml(_toml(tmp_path, "[model]\nts = = 3\n"))


def test_not_utf8(tmp_path):
    path = tmp_path / "c.toml"
    path.write_bytes(b'[model]\nname = "\xff"\n')
    with pytest.raises(ConfigError):
        load_toml(path)


def test_unknown_table_suggests(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown table \[modle\] \(did you mean 'model'\?\)"):
        load_toml(_toml(tmp_path, "[modle]\nts = 0.001\n"))


def test_unknown_table_without_close_match(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown table \[zzz\]$"):
        load_toml(_toml(tmp_path, "[zzz]\nx = 1\n"))


def test_top_level_key_is_not_a_table(tmp_path):
    with pytest.raises(ConfigError, match=r"'model' must be a table"):
        load_toml(_toml(tmp_path, "model = 3\n"))


def test_unknown_key_in_model_suggests(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown key 'tau' in \[model\] \(did you mean 'tau_f'\?\); known keys: ts"):
        _build(tmp_path, "[model]\ntau = 0.05\n")


def test_unknown_key_in_coba_suggests(tmp_path):
    with pytest.raises(ConfigError, match=r"unknown key 'gmin' in \[coba\] \(did you mean 'g_min'\?\)"):
        _build(tmp_path, "[coba]\ngmin = 0.1\n")


def test_wrong_type(tmp_path):
    with pytest.raises(ConfigError, match=r"\[model\] ts must be a number, got 'abc'"):
        _build(tmp_path, '[model]\nts = "abc"\n')


def test_bool_is_not_a_number(tmp_path):
    with pytest.raises(ConfigError, match=r"\[model\] kd must be a number, got True"):
        _build(tmp_path, "[model]\nkd = true\n")


def test_infinite_number(tmp_path):
    with pytest.raises(ConfigError, match=r"\[coba\] g_min must be finite"):
        _build(tmp_path, "[coba]\ng_min = inf\n")


@pytest.mark.parametrize("value", ["0", "-1", "0.0"])
def test_non_positive_ts(tmp_path, value):
    with pytest.raises(ModelError, match=r"\[model\] ts must be a positive number"):
        _build(tmp_path, f"[model]\nts = {value}\n")


def test_delay_must_be_whole(tmp_path):
    with pytest.raises(ConfigError, match=r"\[model\] delay must be a whole number, got 1\.5"):
        _build(tmp_path, "[model]\ndelay = 1.5\n")


def test_q_noise_of_wrong_length(tmp_path):
    with pytest.raises(ModelError, match=r"q_noise needs 4 values .* got 3"):
        _build(tmp_path, "[model]\nq_noise = [1e-4, 1e-12, 1e-4]\n")


def test_q_noise_length_follows_delay(tmp_path):
    config = _build(tmp_path, "[model]\ndelay = 2\nq_noise = [1e-4, 1e-12, 1e-12, 1e-12, 1e-4]\n")
    assert config.model.delay == 2 and len(config.model.q_noise) == 5
    with pytest.raises(ModelError, match=r"q_noise needs 5 values"):
        _build(tmp_path, "[model]\ndelay = 2\n")


def test_q_noise_must_be_a_list(tmp_path):
    with pytest.raises(ConfigError, match=r"\[model\] q_noise must be a list of numbers"):
        _build(tmp_path, "[model]\nq_noise = 1e-4\n")


def test_coba_string_and_bool_kinds(tmp_path):
    with pytest.raises(ConfigError, match=r"\[coba\] compensate must be true or false, got 1"):
        _build(tmp_path, "[coba]\ncompensate = 1\n")
    with pytest.raises(ConfigError, match=r"\[coba\] initial_state must be a string"):
        _build(tmp_path, "[coba]\ninitial_state = 0\n")


def test_errors_are_one_family(tmp_path):
    for text in ('[model]\nts = "x"\n', "[model]\nts = 0\n", "[signals]\nforse = 'Fz'\n"):
        with pytest.raises(StiffcliError):
            _build(tmp_path, text)


def test_config_from_tables_builds_params():
    config = config_from_tables(
        {
            "model": {"ts": 0.002, "kd": 12, "nominal_stiffness": 1500.0, "q_noise": [1, 2, 3, 4]},
            "coba": {
                "candidates": [200, 5000],
                "g_min": 0.01,
                "compensate": True,
                "initial_state": "zero",
                "initial_estimate": 900,
            },
            "signals": {"force": "Fz", "t": "stamp"},
        },
        sources=("a.toml",),
    )
    assert config.model == ModelParams(ts=0.002, kd=12.0, nominal_stiffness=1500.0, q_noise=(1.0, 2.0, 3.0, 4.0))
    assert config.of("coba") == CobaParams(
        candidates=(200.0, 5000.0), g_min=0.01, compensate=True, initial_state="zero", initial_estimate=900.0
    )
    assert isinstance(config.model.kd, float)
    assert dict(config.signals) == {"force": "Fz", "t": "stamp"}
    assert config.sources == ("a.toml",)


def test_empty_tables_give_defaults():
    assert config_from_tables({}) == Config()
    assert config_from_tables({"simulate": {"seed": 3}}) == Config()  # provenance only


def test_unknown_signal_name():
    with pytest.raises(
        ConfigError,
        match=r"unknown signal 'forse' in \[signals\] \(did you mean 'force'\?\); "
        r"signals are: t, force",
    ):
        config_from_tables({"signals": {"forse": "Fz"}})


@pytest.mark.parametrize("value", ["", 3])
def test_signal_column_must_be_a_name(value):
    with pytest.raises(ConfigError, match=r"\[signals\] force must be a column name"):
        config_from_tables({"signals": {"force": value}})


def test_merge_later_layer_wins_per_key():
    low = {"model": {"ts": 0.001, "kd": 10.0}, "coba": {"g_min": 0.002}}
    mid = {"model": {"kd": 12.0}, "signals": {"force": "Fz"}}
    high = {"model": {"ts": 0.002}, "signals": {"force": "F"}}
    merged = merge_tables(low, mid, high)
    assert merged == {"model": {"ts": 0.002, "kd": 12.0}, "coba": {"g_min": 0.002}, "signals": {"force": "F"}}
    assert low == {"model": {"ts": 0.001, "kd": 10.0}, "coba": {"g_min": 0.002}}  # inputs untouched
    assert merge_tables(high, low)["model"] == {"ts": 0.001, "kd": 10.0}


def test_dump_toml_round_trip():
    tables = {
        "model": {"ts": 0.0012, "kd": 10.0, "delay": 1, "q_noise": [0.0001, 1e-12, 1e-12, 0.0001], "big": 1e300},
        "coba": {"compensate": True, "other": False, "initial_state": "first_sample", "neg": -3, "empty": []},
        "simulate": {
            "scenario": 'say "hi"',
            "path": "C:\\logs\\run.csv",
            "schedule": [[0.0, 3000.0], [1.8, 300.0]],
            "names": ["a", 'b"c'],
            "unicode": "µN – ok",
            "third": 0.1 + 0.2,
        },
    }
    text = dump_toml(tables, header="line one\nline two")
    assert text.startswith("# line one\n# line two\n")
    assert tomllib.loads(text) == tables


def test_dump_toml_writes_non_finite_floats():
    back = tomllib.loads(dump_toml({"x": {"a": float("inf"), "b": float("-inf")}}))
    assert back == {"x": {"a": float("inf"), "b": float("-inf")}}


def test_dump_toml_rejects_other_types():
    with pytest.raises(TypeError, match="cannot write dict"):
        dump_toml({"x": {"a": {"nested": 1}}})


def test_dump_toml_escapes_newlines():
    tables = {"signals": {"force": "F\nz"}}
    assert tomllib.loads(dump_toml(tables)) == tables


def test_config_tables_round_trip_through_toml():
    config = config_from_tables(
        {"model": {"kd": 12.5}, "coba": {"initial_estimate": 700.0}, "signals": {"force": "Fz"}}
    )
    back = config_from_tables(tomllib.loads(dump_toml(config.tables())))
    assert back == config


def test_config_tables_omit_unset_initial_estimate():
    tables = Config().tables()
    assert "initial_estimate" not in tables["coba"]
    assert "signals" not in tables
    assert config_from_tables(tomllib.loads(dump_toml(tables))) == Config()


def test_canonical_signals_start_with_time():
    assert CANONICAL_SIGNALS[0] == "t"
    assert {"force", "command", "active_state", "nominal_stiffness", "stiffness"} <= set(CANONICAL_SIGNALS)


# --- the key types come from the parameter dataclasses --------------------------------------------

_WRONG = {"number": "x", "numbers": "x", "int": 1.5, "bool": 1, "string": 3, "table": 3, "axes": 3}


@pytest.mark.parametrize("table", ["model", *PARAMETER_TABLES, "log"])
def test_every_key_refuses_a_value_of_another_kind(table):
    cls = {"model": ModelParams, "log": LogOptions, **PARAMETER_TABLES}[table]
    for f in fields(cls):
        with pytest.raises(ConfigError, match=rf"\[{re.escape(table)}\] {f.name} must be"):
            config_from_tables({table: {f.name: _WRONG[_kinds(cls)[f.name]]}})


def test_key_kinds_follow_the_field_types():
    assert _kinds(ModelParams)["delay"] == "int" and _kinds(ModelParams)["q_noise"] == "numbers"
    assert _kinds(AsbaParams)["w"] == "int"  # int | None: TOML has no None
    assert _kinds(CobaParams)["initial_estimate"] == "number"
    assert _kinds(LogOptions) == {"axis": "axes", "time": "string", "offsets": "table", "resample": "bool"}


# --- the resolver ------------------------------------------------------------------------------------


def _log_with_sidecar(tmp_path, sidecar: str):
    log = tmp_path / "run.csv"
    log.write_text("t,force\n0,0\n")
    (tmp_path / "run.toml").write_text(sidecar)
    return log


def test_resolver_precedence(tmp_path):
    log = _log_with_sidecar(
        tmp_path,
        '[model]\nts = 0.002\nkd = 12.0\n[coba]\ng_min = 0.01\n[signals]\nforce = "Fz"\n[simulate]\nseed = 1\n',
    )
    user_file = tmp_path / "user.toml"
    user_file.write_text('[model]\nkd = 15.0\n[signals]\nforce = "Fz"\ncommand = "u"\n')
    resolver = Resolver(log, UserConfig.load(user_file), CommandLine(signals={"force": "F"}, axis="y"))
    assert dict(resolver.reading.signals) == {"force": "F", "command": "u"}  # --signal over -c over sidecar
    assert resolver.reading.log.axis == "y"
    record = {"model": {"ts": 0.003, "r_noise": 2.0}, "signals": {"force": "ignored"}}
    config = resolver.config(resolver.meta(record), ("run.mcap (metadata record)", str(log.with_suffix(".toml"))))
    assert config.model.ts == 0.002  # the sidecar over the log's own record
    assert config.model.r_noise == 2.0  # the record over the defaults
    assert config.model.kd == 15.0  # the user's file over the sidecar
    assert config.of("coba").g_min == 0.01
    assert dict(config.signals) == {"force": "F", "command": "u"}
    assert config.sources == ("run.mcap (metadata record)", str(log.with_suffix(".toml")), str(user_file))


def test_the_sidecar_configures_every_estimator_table(tmp_path):
    log = _log_with_sidecar(tmp_path, "[coba-window]\nwindow = 0.2\n[anne]\norder = 2\nneighbours = 3\n")
    resolver = Resolver(log, UserConfig(), CommandLine())
    config = resolver.config(resolver.meta({}), ())
    assert config.of("coba-window").window == 0.2
    assert (config.of("anne").order, config.of("anne").neighbours) == (2, 3)


def test_the_command_line_model_file_wins(tmp_path):
    log = _log_with_sidecar(tmp_path, '[anne]\nmodel = "side.pt"\n')
    user_file = tmp_path / "user.toml"
    user_file.write_text('[anne]\nmodel = "user.pt"\n')
    for cli, expected in ((CommandLine(), "user.pt"), (CommandLine(anne_model=Path("cli.pt")), "cli.pt")):
        resolver = Resolver(log, UserConfig.load(user_file), cli)
        assert resolver.config(resolver.meta({}), ()).of("anne").model == expected


def test_estimate_reads_the_sidecar_once(tmp_path, monkeypatch):
    import stiffcli.config as config_module
    from stiffcli.app.estimate import estimate_log
    from stiffcli.sim import ScenarioOptions, build_scenario, simulate_to_file

    log = tmp_path / "run.csv"
    simulate_to_file(build_scenario("step", ScenarioOptions(duration=0.2)), log, scenario="step")
    read = []
    real = config_module.load_toml
    monkeypatch.setattr(config_module, "load_toml", lambda path: read.append(path) or real(path))
    estimate_log(log)
    assert read == [log.with_suffix(".toml")]


def test_a_bad_command_line_signal_is_refused_before_the_log_is_read(tmp_path):
    with pytest.raises(ConfigError, match="unknown signal 'forse'"):
        Resolver(tmp_path / "missing.csv", UserConfig(), CommandLine(signals={"forse": "F"}))


# --- TOML nested too deeply ------------------------------------------------------------------------

_DEEP_TOML = "[model]\nts = " + "[" * 5000 + "]" * 5000 + "\n"


def test_a_toml_nested_too_deeply_is_one_config_error(tmp_path):
    with pytest.raises(ConfigError, match="nests too deeply"):
        load_toml(_toml(tmp_path, _DEEP_TOML))


@pytest.mark.parametrize("where", ["-c", "sidecar", "inspect", "simulate -c"])
def test_every_command_reports_a_toml_nested_too_deeply_in_one_line(tmp_path, where):
    from tests.cli_helpers import invoke, one_line_error

    log = tmp_path / "run.csv"
    log.write_text(Path("sample_logs/matched_ks1000.csv").read_text())
    deep = _toml(tmp_path, _DEEP_TOML, "deep.toml")
    if where in ("sidecar", "inspect"):
        deep.rename(tmp_path / "run.toml")
    args = {
        "-c": ("estimate", log, "-c", deep, "-o", tmp_path / "out"),
        "sidecar": ("estimate", log, "-o", tmp_path / "out"),
        "inspect": ("inspect", log),
        "simulate -c": ("simulate", tmp_path / "sim.csv", "-c", deep),
    }[where]
    one_line_error(invoke(*args), "nests too deeply")

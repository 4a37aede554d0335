"""Config files: arbitrary TOML through ``--config`` either works or gives one ConfigError line.

Library level: ``config_from_tables`` on any tables gives a Config or a ConfigError/ModelError, and
when exactly one key is wrong the message names it. Command level: ``estimate -c FILE`` on any
TOML text (valid or not) succeeds or prints one ``Error: ...`` line with exit status 1.
"""

from __future__ import annotations

import json
import math
import re
import tempfile
from pathlib import Path

import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from stiffcli.config import CANONICAL_SIGNALS, Config, config_from_tables
from stiffcli.errors import ConfigError, ModelError, StiffcliError
from tests.cli_helpers import invoke
from tests.robustness.fuzzkit import ROBUST, ROBUST_FILES, SAMPLES

KEYS = {
    "model": ["ts", "kd", "tau_f", "nominal_stiffness", "r_noise", "q_noise", "delay"],
    "coba": ["candidates", "gains", "g_min", "compensate", "compensation_tau", "initial_state", "initial_estimate"],
    "asba": ["candidates", "t_i", "w", "w2", "t_l", "t_lse", "t_u", "t_o", "initial_estimate", "cache"],
    "rls": ["threshold", "memory_s", "forgetting", "onset", "initial_covariance"],
    "anne": ["model", "order", "neighbours", "initial_estimate"],
    "signals": list(CANONICAL_SIGNALS),
    "log": ["axis", "time", "offsets", "resample"],
}
SAMPLE = SAMPLES / "matched_ks1000.csv"

scalars = (
    st.booleans()
    | st.integers(-(2**63), 2**63 - 1)
    | st.floats()  # NaN and inf are valid TOML (nan, inf)
    | st.text(max_size=12)
    | st.sampled_from(["z", "x", "log", "header", "auto", "zero", "first_sample", "force", "Fz", ""])
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=8,
)
# numbers near the valid ranges, where most of the checks are
near = st.sampled_from([0, 1, 2, 4, -1, 0.0, -0.0, 1e-300, 0.0012, 0.5, 0.995, 1.0, 1.5, 800.0, 1e12, 1e308, -1e308])
key_values = values | near | st.lists(near, max_size=6)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")  # TOML forbids a raw DEL
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{_toml(k)} = {_toml(v)}" for k, v in value.items()) + "}"


def toml_text(tables: dict) -> str:
    lines = []
    for table, body in tables.items():
        lines.append(f"[{_toml(table)}]")
        lines.extend(f"{_toml(k)} = {_toml(v)}" for k, v in body.items())
    return "\n".join(lines) + "\n"


_known_tables = st.sampled_from(list(KEYS) + ["simulate"])
table_names = st.one_of(_known_tables, _known_tables, _known_tables, st.text(min_size=1, max_size=8))
CHEAP = settings(ROBUST, max_examples=200)  # library calls only: many examples are affordable


@st.composite
def config_tables(draw):
    tables = {}
    for name in draw(st.lists(table_names, unique=True, max_size=4)):
        known = st.sampled_from(KEYS[name]) | st.text(min_size=1, max_size=8) if name in KEYS else st.text(max_size=8)
        keys = draw(st.lists(known, unique=True, max_size=4))
        tables[name] = {k: draw(key_values) for k in keys}
    return tables


@CHEAP
@given(tables=config_tables())
def test_config_from_any_tables_is_a_config_or_our_error(tables):
    tables = {k: v for k, v in tables.items() if k != "simulate"}  # [simulate] is provenance, not read here
    try:
        config = config_from_tables(tables)
    except (ConfigError, ModelError) as err:
        assert "\n" not in str(err)
        return
    assert isinstance(config, Config)


@CHEAP
@given(table=st.sampled_from([t for t in KEYS if t != "signals"]), data=st.data())
def test_one_bad_key_is_named_in_the_error(table, data):
    key = data.draw(st.sampled_from(KEYS[table]) | st.text(min_size=1, max_size=8), label="key")
    value = data.draw(key_values, label="value")
    try:
        config_from_tables({table: {key: value}})
    except (ConfigError, ModelError) as err:
        message = str(err)
        assert "\n" not in message
        # the key by name (also in a message about two keys, "neighbours (2) must exceed order (2)")
        named = re.search(r"(?<![\w])" + re.escape(key) + r"(?![\w])", message)
        assert repr(key) in message or named or (table == "log" and key == "offsets" and "[log.offsets]" in message), (
            message
        )


@ROBUST_FILES
@given(tables=config_tables())
def test_estimate_with_any_toml_config_works_or_prints_one_error_line(tables):
    _run_with_config(toml_text(tables))


numbers_near = near | st.floats() | st.integers(-5, 10)


@st.composite
def plausible_tables(draw):
    """Known tables and keys with numbers in and around their ranges (the values users get wrong)."""
    tables = {}
    for name in draw(st.lists(st.sampled_from(["model", "coba", "rls", "asba"]), unique=True, min_size=1, max_size=2)):
        keys = draw(st.lists(st.sampled_from(KEYS[name]), unique=True, min_size=1, max_size=2))
        tables[name] = {k: draw(numbers_near | st.lists(numbers_near, max_size=5) | st.booleans()) for k in keys}
    return tables


@settings(ROBUST_FILES, max_examples=60)
@given(tables=plausible_tables())
def test_estimate_with_out_of_range_numbers_works_or_prints_one_error_line(tables):
    _run_with_config(toml_text(tables))


@ROBUST_FILES
@given(text=st.text(max_size=200) | st.sampled_from(["[model", "[model]\nts = ", "a = 1\n", "[[model]]\nts=1", "x"]))
def test_estimate_with_arbitrary_config_text_works_or_prints_one_error_line(text):
    _run_with_config(text)


def _run_with_config(text: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "cfg.toml"
        cfg.write_text(text, encoding="utf-8", errors="surrogatepass")
        outdir = Path(tmp) / "out"
        result = invoke(
            "estimate", str(SAMPLE), "-c", str(cfg), "-o", str(outdir), "--no-plots", "-e", "coba", "-e", "rls"
        )
        if result.exception is not None and not isinstance(result.exception, SystemExit):
            raise result.exception
        assert "Traceback" not in result.output
        record = event if currently_in_test_context() else (lambda _: None)
        if result.exit_code == 0:
            record("exit status 0")
            assert (outdir / "estimates.csv").is_file()
            return
        assert result.exit_code == 1
        lines = result.stderr.strip().split("\n")
        assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
        assert not outdir.exists()
        record("exit status 1: " + re.sub(r"\S*/\S*", "FILE", lines[0])[7:45])


def test_a_wrong_type_names_table_key_and_value(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[coba]\ng_min = "small"\n')
    result = invoke("estimate", str(SAMPLE), "-c", str(cfg), "-o", str(tmp_path / "o"))
    assert result.exit_code == 1
    assert result.stderr == "Error: [coba] g_min must be a number, got 'small'\n"


def test_stiffcli_error_is_the_root_of_config_errors():
    assert issubclass(ConfigError, StiffcliError) and issubclass(ModelError, StiffcliError)


def _estimate_with(tmp_path, text):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    return invoke("estimate", str(SAMPLE), "-e", "coba", "-c", str(cfg), "-o", str(tmp_path / "o"), "--no-plots")


def test_a_huge_damping_gain_is_an_error_line_not_a_traceback(tmp_path):
    result = _estimate_with(tmp_path, "[model]\nkd = 1e200\n")
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert result.exit_code == 1 and "kd * ts must be at most 700" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_the_unstable_gains_message_does_not_suggest_the_same_gains(tmp_path):
    result = _estimate_with(tmp_path, "[model]\nkd = 0.0\n")
    assert result.exit_code == 1 and "unstable" in result.stderr
    failed = re.search(r"gains (\[[^\]]*\])", result.stderr).group(1)
    assert f"try gains = {failed}" not in result.stderr, result.stderr


@pytest.mark.parametrize(
    "text",
    ['["a\\nb"]\nx = 1\n', '[log.offsets]\n"force\\nx" = "soon"\n', '["\\u001b[31mred"]\n'],
    ids=["table", "offset-value", "escape-sequence"],
)
def test_odd_names_from_the_file_stay_on_one_line(text):
    _run_with_config(text)


def test_an_offset_for_an_odd_signal_name_stays_on_one_line():
    _run_with_config('[log.offsets]\n"force\\nx" = 0.1\n')

"""A seeded fuzz of config values: any key of any table (every field of every parameter class the
registry knows, [log] and [signals]) set to an absurd value — NaN, infinities, magnitudes near the
float limits, huge whole numbers, arrays nested up to thousands deep, the wrong type — written as a
TOML file and read as ``-c`` would read it: the result is a Config or one of our errors naming the
file or the key, never another exception (a RecursionError, an OverflowError, a TypeError)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from stiffcli.config import _kinds, config_from_tables, load_toml
from stiffcli.errors import StiffcliError
from stiffcli.estimators.registry import PARAMETER_TABLES
from stiffcli.model.params import ModelParams
from tests.robustness.fuzzkit import ROBUST_FILES

TABLES = {"model": ModelParams, **PARAMETER_TABLES}
KEYS = [(table, key) for table, cls in TABLES.items() for key in _kinds(cls)]
KEYS += [("log", "resample"), ("log", "axis"), ("log", "offsets"), ("signals", "force"), ("signals", "position")]


def _number(v: float) -> str:
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


ABSURD_NUMBERS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -5e-324, 0.0, -0.0]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=1e100, max_value=1e308).map(lambda v: v * (-1) ** int(v % 2)),
)
ABSURD_TEXT = st.one_of(
    ABSURD_NUMBERS.map(_number),
    st.sampled_from([str(2**63), str(-(2**63) - 1), str(10**400), "true", '"x"', '""', "{}", "[]", "{ a = 1 }"]),
    st.integers(1, 3000).map(lambda n: "[" * n + "1.0" + "]" * n),  # deep nesting
    st.lists(ABSURD_NUMBERS.map(_number), min_size=0, max_size=6).map(lambda xs: "[" + ", ".join(xs) + "]"),
)


@settings(ROBUST_FILES, max_examples=300)  # each example reads one small file
@given(
    entries=st.lists(st.tuples(st.sampled_from(KEYS), ABSURD_TEXT), min_size=1, max_size=4, unique_by=lambda e: e[0])
)
def test_any_absurd_value_of_any_key_is_a_config_or_our_error(tmp_path_factory, entries):
    by_table: dict[str, list[str]] = {}
    for (table, key), text in entries:
        by_table.setdefault(table, []).append(f"{key} = {text}")
    toml = "".join(f"[{t}]\n" + "\n".join(lines) + "\n" for t, lines in by_table.items())
    path = tmp_path_factory.mktemp("cfg") / "c.toml"
    path.write_text(toml)
    try:
        config_from_tables(load_toml(path))
    except StiffcliError as err:
        message = str(err)
        assert "\n" not in message
        assert str(path) in message or any(key in message for (_, key), _ in entries), message

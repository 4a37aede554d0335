"""Messages that must say what is wrong in one accurate line: a model file that would run code,
a UTF-16 CSV, a nominal stiffness of 1e308 in a config or in the log, a corrupt log in compare."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.cli_helpers import error_after_progress, invoke, ok, one_line_error

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_logs" / "matched_ks1000.csv"


def _log_copy(folder: Path, name: str = "run.csv") -> Path:
    """The sample log and its sidecar, copied into ``folder`` as ``name``."""
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / name
    shutil.copy(SAMPLE, out)
    shutil.copy(SAMPLE.with_suffix(".toml"), out.with_suffix(".toml"))
    return out


# --- a model file that would run code -------------------------------------------------------------


def _system_pickle(command: str) -> bytes:
    """{"meta": os.system(command), "tensors": {}} as protocol-2 opcodes: GLOBAL 'os system', REDUCE."""

    def text(s: str) -> bytes:
        data = s.encode()
        return b"X" + len(data).to_bytes(4, "little") + data

    return b"\x80\x02}(" + text("meta") + b"cos\nsystem\n(" + text(command) + b"tR" + text("tensors") + b"}u."


def test_a_model_file_that_would_call_os_system_is_not_loaded_and_says_so_in_one_line(tmp_path):
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pt"
    with zipfile.ZipFile(evil, "w") as archive:  # laid out as torch.save writes it
        archive.writestr("evil/data.pkl", _system_pickle(f"touch {marker}"))
        archive.writestr("evil/byteorder", b"little")
        archive.writestr("evil/version", b"3\n")
    out = tmp_path / "out"
    line = one_line_error(
        invoke("estimate", SAMPLE, "-e", "anne", "--model", evil, "-o", out),
        f"{evil} is not a stiffcli ANNE model and was not loaded",
        "os.system",
    )
    assert "weights_only=False" not in line.replace("do not open it with torch.load(weights_only=False)", "")
    assert not marker.exists() and not out.exists()


# --- UTF-16 CSV ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("encoding", "said"),
    [
        ("utf-16", "UTF-16 text (little-endian, with a byte-order mark)"),  # what Windows tools write
        ("utf-16-be-bom", "UTF-16 text (big-endian, with a byte-order mark)"),
        ("utf-16-le", "UTF-16 text (little-endian, without a byte-order mark)"),
        ("utf-16-be", "UTF-16 text (big-endian, without a byte-order mark)"),
        ("utf-32", "UTF-32 text (little-endian, with a byte-order mark)"),
    ],
)
def test_a_utf16_csv_is_named_as_such_with_the_documented_advice(tmp_path, encoding, said):
    log = _log_copy(tmp_path)
    text = SAMPLE.read_text()
    data = ("\ufeff" + text).encode("utf-16-be") if encoding == "utf-16-be-bom" else text.encode(encoding)
    log.write_bytes(data)
    line = one_line_error(invoke("estimate", log, "-o", tmp_path / "out"), f"{log} is {said}, not UTF-8")
    assert line.endswith("save it as UTF-8 CSV")
    assert "binary data" not in line and not (tmp_path / "out").exists()


def test_binary_data_with_zero_bytes_is_still_binary_data(tmp_path):
    log = tmp_path / "run.csv"
    log.write_bytes(np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8).tobytes() + b"\x00" * 8)
    one_line_error(invoke("estimate", log, "-o", tmp_path / "out"), "holds binary data that is not a known log format")


def test_latin1_text_keeps_its_documented_message(tmp_path):
    log = tmp_path / "run.csv"
    log.write_bytes(SAMPLE.read_text().replace("force", "forcé", 1).encode("latin-1"))
    message = "is neither UTF-8 text nor a known binary log format"
    one_line_error(invoke("estimate", log, "-o", tmp_path / "out"), message)


# --- 1e308 in the config and in the log ----------------------------------------------------------


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("nominal_stiffness = 1e308", "[model] nominal_stiffness must be within (0, 1e+09] N/m, got 1e+308"),
        ("q_noise = [1e308, 1.0, 1.0, 1.0]", "[model] q_noise entries must be within [0, 1e+12], got 1e+308"),
    ],
)
@pytest.mark.parametrize("estimator", ["coba", "asba"])
def test_a_config_value_of_1e308_is_blamed_on_its_key(tmp_path, table, message, estimator):
    config = tmp_path / "robot.toml"
    config.write_text(f"[model]\n{table}\n")
    line = one_line_error(invoke("estimate", SAMPLE, "-e", estimator, "-c", config, "-o", tmp_path / "o"), message)
    assert "controllable" not in line and "recomputed" not in line


@pytest.mark.parametrize("value", [1e308, float("inf"), 1e12, 0.0, -500.0])
@pytest.mark.parametrize("first", [True, False])
@pytest.mark.parametrize("estimator", ["coba", "asba"])
def test_a_nominal_stiffness_signal_beyond_its_bound_is_blamed_on_the_log(tmp_path, value, first, estimator):
    log = _log_copy(tmp_path)
    frame = pd.read_csv(log)
    frame = frame.drop(columns=["active_state"]).astype({"nominal_stiffness": float})  # asba replays the AOB
    row = 0 if first else 300
    frame.loc[row:, "nominal_stiffness"] = value
    frame.to_csv(log, index=False)
    line = one_line_error(
        invoke("estimate", log, "-e", estimator, "-o", tmp_path / "o"),
        f"{log}: signal 'nominal_stiffness' (column 'nominal_stiffness') has a sample of {value:g} N/m",
        f"at row {row + 2} (t = ",
        "within (0, 1e+09] N/m",
    )
    assert "controllable" not in line and "initial_estimate" not in line and "recomputed" not in line


# --- compare and a corrupt log -------------------------------------------------------------------


def test_compare_refusing_a_corrupt_log_among_good_ones_mentions_skip_bad(tmp_path):
    logs = tmp_path / "logs"
    _log_copy(logs, "a.csv")
    _log_copy(logs, "b.csv")
    mcap = REPO / "sample_logs" / "sponge_contact_ks500.mcap"
    (logs / "cut.mcap").write_bytes(mcap.read_bytes()[:20000])
    line = error_after_progress(  # after "compared 1/3 logs: a" and "compared 2/3 logs: b"
        invoke("compare", logs, "-o", tmp_path / "out", "--no-plots"), f"{logs / 'cut.mcap'}", "--skip-bad"
    )
    # no report; the logs done before it (a and b, one part: the same bytes) are kept, each part whole
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["results"]
    assert len(list((tmp_path / "out" / "results").glob("*.parquet"))) == 1
    assert "pass --skip-bad to compare the other logs without it; the 2 log(s) done are kept" in line, line
    assert line.endswith("add --resume to go on without estimating them again"), line
    ok(invoke("compare", logs, "-o", tmp_path / "out", "--no-plots", "--skip-bad", "--resume"))
    assert (tmp_path / "out" / "metrics.csv").is_file()


def test_compare_of_one_corrupt_log_does_not_suggest_skip_bad(tmp_path):
    log = tmp_path / "cut.mcap"
    log.write_bytes((REPO / "sample_logs" / "sponge_contact_ks500.mcap").read_bytes()[:20000])
    line = one_line_error(invoke("compare", log, "-o", tmp_path / "out", "--no-plots"), str(log))
    assert "--skip-bad" not in line

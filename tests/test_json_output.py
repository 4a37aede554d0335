"""``--json`` on estimate and compare: one JSON document on standard output for scripts, the text a
person reads on standard error; on a failure the one ``Error: ...`` line and nothing on stdout."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.cli_helpers import invoke, ok, one_line_error

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"
MATCHED = SAMPLES / "matched_ks1000.csv"
UNDER = SAMPLES / "under_ks2000_ksn1000.csv"


def test_estimate_json_is_one_document_with_what_summary_json_says(tmp_path):
    bare = tmp_path / "bare.csv"  # no sidecar: coba warns that it ran on the built-in model
    bare.write_bytes(MATCHED.read_bytes())
    logs, out = (bare, UNDER), tmp_path / "OUT"
    plain = ok(invoke("estimate", *logs, "-e", "coba", "-e", "rls", "--no-plots", "-o", tmp_path / "plain"))
    result = ok(invoke("estimate", *logs, "-e", "coba", "-e", "rls", "--no-plots", "-o", out, "--json"))
    doc = json.loads(result.stdout)
    assert (doc["version"], doc["command"]) == (1, "estimate")
    assert [entry["log"] for entry in doc["logs"]] == [str(bare), str(UNDER)]
    for entry, log in zip(doc["logs"], logs, strict=True):
        assert entry["output"] == str(out / log.stem)
        assert entry["files"] == ["estimates.csv", "summary.json"]
        assert entry["summary"] == json.loads((out / log.stem / "summary.json").read_text())
        assert entry["warnings"] == [f"{log.name}: {w}" for w in entry["summary"]["warnings"]]
    assert "built-in defaults" in doc["logs"][0]["warnings"][0]
    assert doc["logs"][1]["summary"]["estimators"]["coba"]["final"] == pytest.approx(2000.0, rel=0.01)
    assert doc["warnings"] == [w for entry in doc["logs"] for w in entry["warnings"]]
    # the text goes to stderr instead, the same lines as without --json (paths aside)
    text = result.stderr.replace(str(out), str(tmp_path / "plain"))
    assert text == plain.output  # stdout and stderr of the plain run, in the order printed
    assert "Warning: bare.csv: model parameters are all built-in defaults" in text


def test_estimate_json_with_quiet_prints_only_the_document(tmp_path):
    result = ok(invoke("estimate", MATCHED, "-e", "coba", "--no-plots", "-o", tmp_path / "o", "--json", "-q"))
    assert result.stderr == ""
    summary = json.loads(result.stdout)["logs"][0]["summary"]
    assert summary["estimators"]["coba"]["final"] == pytest.approx(1000.0, rel=0.01)


def test_compare_json_is_one_document_with_the_metrics(tmp_path):
    out = tmp_path / "cmp"
    result = ok(invoke("compare", MATCHED, UNDER, "-e", "coba", "--baseline", "rls", "--no-plots", "-o", out, "--json"))
    doc = json.loads(result.stdout)
    assert (doc["version"], doc["command"]) == (1, "compare")
    assert doc["output"] == str(out) and "summary.json" in doc["files"] and "metrics.csv" in doc["files"]
    assert doc["estimators"] == ["coba", "rls"] and doc["baseline"] == "rls"
    summary = json.loads((out / "summary.json").read_text())
    assert [entry["log"] for entry in doc["logs"]] == ["matched_ks1000", "under_ks2000_ksn1000"]
    for entry, written in zip(doc["logs"], summary["logs"], strict=True):
        assert entry["path"] == written["path"] and entry["metrics"] == written["metrics"]
    assert doc["skipped"] == {} and doc["warnings"] == []
    # on stderr: each log's lines, then its progress line; at the end where the report is
    lines = result.stderr.splitlines()
    assert [line.split()[0] for line in lines[:6]] == ["matched_ks1000:"] * 2 + ["compared"] + [
        "under_ks2000_ksn1000:"
    ] * 2 + ["compared"]
    assert lines[2] == "compared 1/2 logs: matched_ks1000" and lines[-1].startswith(f"wrote {out}/ (")


def test_compare_json_lists_the_logs_left_out_as_warnings(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,force\n")
    result = ok(
        invoke("compare", MATCHED, bad, "-e", "coba", "--no-plots", "--skip-bad", "-o", tmp_path / "c", "--json")
    )
    doc = json.loads(result.stdout)
    assert list(doc["skipped"]) == [str(bad)] and "no samples" in doc["skipped"][str(bad)]
    assert doc["warnings"] == [f"left out {bad}: {doc['skipped'][str(bad)]}"]


@pytest.mark.parametrize("command", ["estimate", "compare"])
def test_json_errors_are_one_line_on_stderr_and_nothing_on_stdout(tmp_path, command):
    result = invoke(command, tmp_path / "missing.csv", "-o", tmp_path / "o", "--json")
    one_line_error(result, "not found")
    assert result.stdout == ""


def test_estimate_json_after_a_bad_log_prints_no_document(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,force\n")
    result = invoke("estimate", MATCHED, bad, "-e", "coba", "--no-plots", "-o", tmp_path / "o", "--json")
    assert result.exit_code == 1 and result.stdout == "" and "Traceback" not in result.output
    lines = result.stderr.splitlines()  # the text of the first log, then the error
    assert lines[0].startswith("matched_ks1000.csv: ") and [x for x in lines if x.startswith("Error: ")] == lines[-1:]
    assert "no samples" in lines[-1] and "kept the outputs of the 1 log before it" in lines[-1]
    assert (tmp_path / "o" / "matched_ks1000" / "summary.json").is_file()


def test_inspect_json_with_quiet_still_prints_the_document():
    """-q silences the text for people; the document a script asked for with --json is not that."""
    result = ok(invoke("inspect", SAMPLES / "sponge_contact_ks500.mcap", "--json", "-q"))
    assert json.loads(result.stdout)["format"] and result.stderr == ""
    assert ok(invoke("inspect", SAMPLES / "sponge_contact_ks500.mcap", "-q")).stdout == ""

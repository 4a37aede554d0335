"""The help a person reads: whole one-line summaries, an example per command that runs as printed,
the estimator names listed and completed, -q/-v everywhere, and the troubleshooting page's lists
of estimators equal to the registry's."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from click.shell_completion import ShellComplete

from stiffcli.cli import main
from stiffcli.estimators.registry import ESTIMATORS, online_names
from tests.cli_helpers import invoke, ok

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = sorted(main.commands)


def _flat(text: str) -> str:
    return " ".join(text.split())


def examples(name: str) -> list[str]:
    """The command lines under "Examples:" in ``stiffcli NAME --help``."""
    text = ok(invoke(name, "--help")).stdout
    found = re.search(r"^\s*Examples:$", text, re.M)
    assert found, f"stiffcli {name} --help has no Examples: section"
    tail = text[found.end() :]
    return [line.strip() for line in tail.splitlines() if line.strip().startswith("stiffcli ")]


def test_group_help_gives_each_command_a_whole_sentence():
    text = ok(invoke("--help")).stdout
    commands = _flat(text.partition("Commands:")[2])
    assert "..." not in commands  # nothing cut
    for name in COMMANDS:
        short = main.commands[name].short_help
        assert short, f"{name} has no short help"
        assert short[0].isupper() and short.endswith("."), short
        assert f"{name} {_flat(short)}" in commands, (name, commands)


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_shows_an_example_of_itself_on_the_sample_logs(name):
    lines = examples(name)
    assert any(shlex.split(line)[1] == name for line in lines), lines
    for line in lines:
        for arg in shlex.split(line):
            if arg.startswith("sample_logs/"):
                assert (ROOT / arg).exists(), (line, arg)


def _all_examples() -> list[tuple[str, str]]:
    """Each command's examples (a command without any gives one empty line, which fails below)."""
    out = []
    for name in COMMANDS:
        try:
            out += [(name, line) for line in examples(name)] or [(name, "")]
        except AssertionError:
            out.append((name, ""))
    return out


@pytest.mark.parametrize(("name", "line"), _all_examples())
def test_every_example_runs_as_printed(name, line, tmp_path, monkeypatch):
    """Pasted in the repository (sample_logs/ beside it), with its outputs in a fresh folder."""
    assert line, f"stiffcli {name} --help shows no example"
    (tmp_path / "sample_logs").symlink_to(ROOT / "sample_logs")
    monkeypatch.chdir(tmp_path)
    args = shlex.split(line)[1:]
    command = main.commands[args[0]]
    if name == "train-anne" or "--suite" in line:  # a suite and its training take minutes: parsed only
        command.make_context(args[0], args[1:])
        return
    if "--no-plots" in {o for p in command.params for o in p.opts}:
        args.append("--no-plots")
    if name == "report":
        _saved_runs(args)
    result = ok(invoke(*args))
    assert "Error" not in result.output


# the saved runs that report's examples read, each made by a compare of the sample logs
_SAVED = {
    "out/ab": ("sample_logs/matched_ks1000.csv", "sample_logs/under_ks2000_ksn1000.csv", "-o", "out/ab"),
    "out/cd": ("sample_logs/over_ks500_ksn2000.csv", "sample_logs/sponge_contact_ks500.csv", "-o", "out/cd"),
    "out/wide": ("sample_logs/matched_ks1000.csv", "-c", "wide.toml", "-o", "out/wide"),
    "out/fleet-store": ("sample_logs/over_ks500_ksn2000.csv", "--store", "out/fleet-store", "-o", "out/fleet-run"),
}


def _saved_runs(args: list[str]) -> None:
    Path("wide.toml").write_text("[coba-window]\nwindow = 0.3\n")
    named = {a.split("=", 1)[-1].removesuffix("/results") for a in args}
    for folder, logs in _SAVED.items():
        if folder in named:
            ok(invoke("compare", *logs, "-e", "coba-window", "-q"))


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_takes_quiet_and_verbose(name):
    opts = {o for p in main.commands[name].params for o in p.opts}
    assert {"-q", "--quiet", "-v", "--verbose"} <= opts
    text = ok(invoke(name, "--help")).stdout
    assert "-q, --quiet" in text and "-v, --verbose" in text


def test_quiet_prints_nothing_and_verbose_more(tmp_path):
    log = ROOT / "sample_logs" / "matched_ks1000.csv"
    assert ok(invoke("inspect", log, "-q")).stdout == ""
    plain = ok(invoke("estimate", log, "-e", "coba", "--no-plots", "-o", tmp_path / "a"))
    loud = ok(invoke("estimate", log, "-e", "coba", "--no-plots", "-o", tmp_path / "b", "-v"))
    assert "force" not in plain.stderr
    assert re.search(r"^\s+force\s+<- force$", loud.stderr, re.M), loud.stderr


def _completions(args: list[str], incomplete: str) -> list[str]:
    return [
        c.value for c in ShellComplete(main, {}, "stiffcli", "_STIFFCLI_COMPLETE").get_completions(args, incomplete)
    ]


@pytest.mark.parametrize(("command", "option"), [("estimate", "-e"), ("compare", "-e"), ("compare", "--baseline")])
def test_estimator_names_are_listed_and_completed(command, option):
    assert _completions([command, "run.csv", option], "") == list(ESTIMATORS)
    assert _completions([command, "run.csv", option], "rls") == ["rls", "rls-joint"]
    text = ok(invoke(command, "--help")).stdout
    assert f"[{'|'.join(ESTIMATORS)}]" in text.replace("\n", "").replace(" ", "")


def test_adapt_completes_the_estimators_that_run_in_the_loop():
    assert _completions(["simulate", "run.csv", "--adapt"], "") == list(online_names())


def test_shell_completion_script_is_documented_and_works():
    doc = (ROOT / "docs" / "quickstart.md").read_text()
    for shell in ("bash", "zsh", "fish"):
        assert f"_STIFFCLI_COMPLETE={shell}_source stiffcli" in doc, shell
    env = {**os.environ, "_STIFFCLI_COMPLETE": "bash_source"}
    script = subprocess.run(
        [sys.executable, "-c", "from stiffcli.cli import main; main(prog_name='stiffcli')"],
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert "_stiffcli_completion" in script.stdout, script


def test_debug_output_has_no_font_manager_lines(tmp_path):
    """-vv in a fresh process (matplotlib looks fonts up once per process) while drawing a picture."""
    env = {**os.environ, "MPLCONFIGDIR": str(tmp_path / "mpl"), "MPLBACKEND": "Agg"}
    log = ROOT / "sample_logs" / "matched_ks1000.csv"
    run = subprocess.run(
        [sys.executable, "-m", "stiffcli", "estimate", str(log), "-e", "coba", "-vv", "-o", str(tmp_path / "o")],
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "o" / "stiffness.png").is_file()  # a picture was drawn, so fonts were looked up
    noisy = [line for line in run.stderr.splitlines() if re.search(r"findfont|font_manager|fontManager", line)]
    assert noisy == [], noisy[:3]
    assert "matplotlib data path" not in run.stderr and "Loaded backend" not in run.stderr
    assert re.search(r"^\s+force\s+<- force$", run.stderr, re.M), run.stderr  # stiffcli's own detail stays


def _doc_list(pattern: str) -> list[list[str]]:
    text = (ROOT / "docs" / "troubleshooting.md").read_text()
    found = [[n.strip() for n in m.split(",")] for m in re.findall(pattern, text)]
    assert found, pattern
    return found


def test_troubleshooting_lists_the_registry_estimators():
    """The messages the page quotes name the estimators the registry has, in its order."""
    unknown, adapt = _doc_list(r"choose from ([a-z, -]+)`")
    assert unknown == list(ESTIMATORS)
    assert adapt == list(online_names())
    every = _doc_list(r"every estimator \(([a-z, -]+)\)")
    assert every == [list(ESTIMATORS)]
    model_based = [n for n, s in ESTIMATORS.items() if s.uniform_period]
    assert _doc_list(r"model-based estimator \(([a-z, -]+)\)") == [model_based] * 2


def test_the_documented_unknown_estimator_message_is_the_real_one():
    row = next(line for line in (ROOT / "docs" / "troubleshooting.md").read_text().splitlines() if "'cobaa'" in line)
    quoted = row.split("`")[1]
    result = invoke("estimate", "run.csv", "-e", "cobaa")
    assert result.exit_code == 2
    assert quoted in _flat(result.stderr), (quoted, result.stderr)


def test_a_misspelt_baseline_names_the_choices():
    result = invoke("compare", "run.csv", "--baseline", "rsl")
    assert result.exit_code == 2
    assert f"choose from {', '.join(ESTIMATORS)}" in _flat(result.stderr)

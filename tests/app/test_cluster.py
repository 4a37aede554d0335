"""``compare --scheduler``: the logs of a comparison on a Dask distributed cluster.

A real cluster on the loopback interface: ``dask scheduler`` and two ``dask worker`` processes
(one thread each, no nanny), started from this environment with this checkout first on the path,
and always ended with their process groups. 200 simulated logs are compared locally once, and on
the cluster; the outputs must be the same bytes, also when a worker is killed in the middle.
"""

from __future__ import annotations

import gc
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import stiffcli
from stiffcli.app.compare import Comparison, LogComparison, compare_logs
from stiffcli.config import ClusterOptions, UserConfig, cluster_options, dump_toml
from stiffcli.errors import ConfigError, StiffcliError
from stiffcli.report.compare_files import write_comparison
from stiffcli.sim import ScenarioOptions, build_scenario, simulate_to_file
from tests.cli_helpers import invoke, ok, one_line_error

pytest.importorskip("distributed")

N_LOGS = 200
ESTIMATORS = dict(estimators=["coba"], baseline="rls")
START_TIMEOUT_S = 120.0  # to stop a hang: the machine may be busy, and workers import numpy and dask


@dataclass
class Cluster:
    address: str
    scheduler: subprocess.Popen
    workers: list[subprocess.Popen]


def _environment() -> dict[str, str]:
    root = str(Path(stiffcli.__file__).resolve().parents[1])
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": root + (os.pathsep + path if path else "")}


def _start(args: list[str], log: Path) -> subprocess.Popen:
    with open(log, "wb") as out:
        return subprocess.Popen(
            [sys.executable, "-m", "dask", *args],
            env=_environment(),
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,  # its own process group, ended whole
        )


def _end(process: subprocess.Popen) -> None:
    if process.poll() is None:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    process.wait(30)


def _wait_for_address(file: Path, scheduler: subprocess.Popen) -> str:
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        assert scheduler.poll() is None, "the scheduler ended"
        try:
            return str(json.loads(file.read_text())["address"])
        except (OSError, ValueError, KeyError):
            time.sleep(0.1)
    raise TimeoutError("the scheduler did not start")


@pytest.fixture
def start_cluster(tmp_path_factory) -> Iterator:
    """Start a scheduler and two workers on 127.0.0.1; all are ended after the test."""
    from distributed import Client

    processes: list[subprocess.Popen] = []

    def start() -> Cluster:
        folder = tmp_path_factory.mktemp("cluster")
        file = folder / "scheduler.json"
        scheduler_args = ["--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(file)]
        processes.append(_start(["scheduler", *scheduler_args], folder / "scheduler.log"))
        address = _wait_for_address(file, processes[-1])
        workers = []
        for i in range(2):
            args = [address, "--nthreads", "1", "--nworkers", "1", "--no-nanny", "--no-dashboard"]
            workers.append(_start(["worker", *args, "--host", "127.0.0.1"], folder / f"worker{i}.log"))
        processes.extend(workers)
        with Client(address, timeout=START_TIMEOUT_S, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        return Cluster(address, processes[-3], workers)

    try:
        yield start
    finally:
        for process in reversed(processes):
            _end(process)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> Path:
    """200 short simulated step logs, each with its own stiffness and noise seed."""
    folder = tmp_path_factory.mktemp("fleet")
    for i in range(N_LOGS):
        options = ScenarioOptions(
            ks=400.0 + 10 * i, ksn=800.0, duration=0.6, steps=((0.2, -5.0),), noise_std=0.02, seed=i
        )
        simulate_to_file(build_scenario("step", options), folder / f"log{i:03d}.csv", scenario="step")
    return folder


@pytest.fixture(scope="module")
def local(fleet, tmp_path_factory) -> tuple[Comparison, Path]:
    comparison = compare_logs([fleet], **ESTIMATORS)
    out = tmp_path_factory.mktemp("local") / "out"
    write_comparison(comparison, out, plots=False)
    return comparison, out


def _same_outputs(comparison: Comparison, reference: Path, out: Path) -> None:
    write_comparison(comparison, out, plots=False)
    for name in ("metrics.csv", "summary.json", "tracking.csv", "report.md", "report.html"):
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name


def test_a_cluster_run_gives_the_local_outputs_byte_for_byte(fleet, local, start_cluster, tmp_path):
    cluster = start_cluster()
    taken: list[str] = []
    on_cluster = compare_logs([fleet], **ESTIMATORS, cluster=ClusterOptions(cluster.address), progress=taken.append)
    assert taken == [f"log{i:03d}" for i in range(N_LOGS)]  # in the order of the logs
    assert [lc.label for lc in on_cluster.logs] == taken
    assert not on_cluster.skipped
    _same_outputs(on_cluster, local[1], tmp_path / "cluster")


def test_a_worker_killed_in_the_middle_is_replaced_and_every_log_is_reported(fleet, local, start_cluster, tmp_path):
    cluster = start_cluster()
    victim = cluster.workers[0]

    def progress(label: str) -> None:
        if label == "log020":  # 20 logs are done, 180 to go: the worker is busy with one
            os.killpg(victim.pid, signal.SIGKILL)
            victim.wait(30)

    on_cluster = compare_logs([fleet], **ESTIMATORS, cluster=ClusterOptions(cluster.address), progress=progress)
    assert victim.returncode == -signal.SIGKILL
    assert cluster.workers[1].poll() is None
    assert len(on_cluster.logs) == N_LOGS and not on_cluster.skipped
    _same_outputs(on_cluster, local[1], tmp_path / "cluster")


def test_a_bad_log_on_a_cluster_is_reported_and_the_rest_finish(fleet, start_cluster, tmp_path):
    cluster = start_cluster()
    folder = tmp_path / "logs"
    folder.mkdir()
    for name in ("log000", "log001"):
        for suffix in (".csv", ".toml"):
            (folder / f"{name}{suffix}").write_bytes((fleet / f"{name}{suffix}").read_bytes())
    bad = folder / "log000b.csv"  # between the two good ones
    bad.write_bytes(np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    local = compare_logs([folder], **ESTIMATORS, skip_bad=True)
    # a cluster run goes on past a log it cannot read, as --skip-bad does
    on_cluster = compare_logs([folder], **ESTIMATORS, cluster=ClusterOptions(cluster.address))
    assert list(on_cluster.skipped) == [str(bad)]
    assert on_cluster.skipped == local.skipped
    write_comparison(local, tmp_path / "local", plots=False)
    _same_outputs(on_cluster, tmp_path / "local", tmp_path / "cluster")


def test_a_scheduler_lost_in_the_middle_is_one_error_line_and_no_report_is_written(fleet, start_cluster, tmp_path):
    cluster = start_cluster()

    def progress(label: str) -> None:
        if label == "log020":
            os.killpg(cluster.scheduler.pid, signal.SIGKILL)
            cluster.scheduler.wait(30)

    config = tmp_path / "cluster.toml"
    config.write_text(dump_toml({"cluster": {"scheduler": cluster.address}}))
    out = tmp_path / "out"
    from stiffcli.app import compare as compare_module

    with pytest.MonkeyPatch.context() as mp:  # the command's progress bar calls back once a log
        real = compare_module.compare_logs
        mp.setattr(compare_module, "compare_logs", lambda *a, **k: real(*a, **(k | {"progress": progress})))
        result = invoke("compare", fleet, "-e", "coba", "-c", config, "-o", out, "--no-plots")
    one_line_error(result, f"the Dask scheduler at {cluster.address} went away")
    assert not (out / "summary.json").exists() and not (out / "report.html").exists()  # no report
    assert "--resume" in result.output  # the logs done are kept in the results store


def test_the_command_runs_on_the_scheduler_of_the_config(fleet, start_cluster, tmp_path):
    cluster = start_cluster()
    logs = [fleet / "log000.csv", fleet / "log001.csv", fleet / "log002.csv"]
    config = tmp_path / "fleet.toml"
    config.write_text(dump_toml({"cluster": {"scheduler": cluster.address}}))
    quiet = ("-e", "coba", "-q", "--no-plots")
    ok(invoke("compare", *logs, *quiet, "-o", tmp_path / "local"))
    ok(invoke("compare", *logs, *quiet, "-c", config, "-o", tmp_path / "cfg"))
    ok(invoke("compare", *logs, *quiet, "--scheduler", cluster.address, "-o", tmp_path / "opt"))
    for name in ("metrics.csv", "summary.json"):
        reference = (tmp_path / "local" / name).read_bytes()
        assert (tmp_path / "cfg" / name).read_bytes() == reference
        assert (tmp_path / "opt" / name).read_bytes() == reference


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _quick_timeout(tmp_path: Path, **cluster: object) -> Path:
    config = tmp_path / "cluster.toml"
    config.write_text(dump_toml({"cluster": {"connect_timeout": 1.0, **cluster}}))
    return config


def test_a_scheduler_that_cannot_be_reached_is_one_error_line(fleet, tmp_path):
    address = f"tcp://127.0.0.1:{_closed_port()}"
    config = _quick_timeout(tmp_path)
    result = invoke("compare", fleet / "log000.csv", "--scheduler", address, "-c", config, "-o", tmp_path / "out")
    one_line_error(result, address, "1 s")
    assert not (tmp_path / "out").exists()
    # the client that could not connect complains as it is collected, after the one line (its close
    # times out too): collected here, not during another test's command
    gc.collect()


@pytest.mark.parametrize("address", ["localhost", "udp://127.0.0.1:8786", "tcp://127.0.0.1:port"])
def test_a_malformed_scheduler_address_is_one_error_line(fleet, tmp_path, address):
    result = invoke("compare", fleet / "log000.csv", "--scheduler", address, "-o", tmp_path / "out")
    one_line_error(result, repr(address), "tcp://HOST:PORT")
    gc.collect()


def test_scheduler_and_jobs_are_one_or_the_other(fleet, tmp_path):
    address = f"tcp://127.0.0.1:{_closed_port()}"
    result = invoke("compare", fleet / "log000.csv", "--scheduler", address, "--jobs", "2", "-o", tmp_path / "out")
    one_line_error(result, "--jobs 2", "--scheduler")


def test_jobs_on_the_command_line_win_over_the_scheduler_of_the_config(fleet, tmp_path):
    config = _quick_timeout(tmp_path, scheduler=f"tcp://127.0.0.1:{_closed_port()}")
    logs = [fleet / "log000.csv", fleet / "log001.csv"]
    ok(invoke("compare", *logs, "-e", "coba", "-c", config, "--jobs", "2", "-o", tmp_path / "out", "-q", "--no-plots"))


def test_without_dask_the_scheduler_option_says_what_to_install(fleet, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed raises ImportError
    result = invoke("compare", fleet / "log000.csv", "--scheduler", "tcp://127.0.0.1:8786", "-o", tmp_path / "out")
    one_line_error(result, "stiffcli[cluster]")


def test_the_cluster_table(tmp_path):
    assert cluster_options(UserConfig()) == ClusterOptions(scheduler=None, connect_timeout=10.0)
    user = UserConfig(tables={"cluster": {"scheduler": "tcp://10.0.0.1:8786", "connect_timeout": 3.0}})
    assert cluster_options(user) == ClusterOptions("tcp://10.0.0.1:8786", 3.0)
    assert cluster_options(user, scheduler="tcp://h:1").scheduler == "tcp://h:1"  # the command line wins
    with pytest.raises(ConfigError, match=r"unknown key 'schedular' in \[cluster\] \(did you mean 'scheduler'\?\)"):
        cluster_options(UserConfig(tables={"cluster": {"schedular": "tcp://h:1"}}))
    with pytest.raises(ConfigError, match=r"\[cluster\] connect_timeout must be within \(0, 3600\] s"):
        cluster_options(UserConfig(tables={"cluster": {"connect_timeout": 0.0}}))


def test_a_local_worker_killed_in_the_middle_is_one_error_line(fleet):
    """The sibling on this machine: a --jobs process that dies (killed, out of memory) breaks the
    pool; the run stops with one error line naming the log, not a traceback."""
    import psutil

    def progress(label: str) -> None:
        if label == "log020":
            # the pool's workers, not multiprocessing's resource tracker (a child too, with spawn)
            children = psutil.Process().children()
            workers = [p for p in children if "resource_tracker" not in " ".join(p.cmdline())]
            assert workers
            workers[0].kill()
            workers[0].wait(30)

    ended = r"a --jobs worker process ended abruptly .* before .*log0\d\d\.csv was compared"
    with pytest.raises(StiffcliError, match=ended):
        compare_logs([fleet], **ESTIMATORS, jobs=2, skip_bad=True, progress=progress)


class _Finished:
    """A Dask future whose task is done: what the client's fetching sees of it."""

    status = "finished"

    def __init__(self, value: object) -> None:
        self.value = value

    def result(self) -> object:
        return self.value


class _Held:
    """A result that says it holds ``nbytes`` (a log's traces) without holding them."""

    def __init__(self, nbytes: int) -> None:
        self.nbytes = nbytes

    def __sizeof__(self) -> int:
        return self.nbytes


class _Gathering:
    def __init__(self) -> None:
        self.sizes: list[int] = []

    def gather(self, futures: list[_Finished]) -> list[object]:
        self.sizes.append(len(futures))
        return [f.result() for f in futures]


@pytest.mark.parametrize("nbytes", [110_000, 40 * 2**20, 170 * 2**20, 2**31])
def test_a_batch_of_finished_results_stays_within_its_bytes(nbytes):
    """The client takes the finished results after the one it waits for in one round trip, but of
    one-hour logs (about 170 MB of traces each) not 64 at once: the batch is bounded in bytes too,
    and has the waited-for result whatever its size."""
    from stiffcli.app import cluster

    futures = [_Finished([_Held(nbytes)]) for _ in range(200)]
    client = _Gathering()
    fetched = cluster._fetch(client, futures, 3)
    assert list(fetched) == list(range(3, 3 + len(fetched)))
    assert len(fetched) <= cluster._BATCH
    assert len(fetched) == 1 or len(fetched) * nbytes <= cluster._BATCH_BYTES
    assert len(fetched) == min(cluster._BATCH, max(1, cluster._BATCH_BYTES // nbytes))  # no fewer than fit
    assert client.sizes == ([len(fetched) - 1] if len(fetched) > 1 else [])  # the rest in one round trip


def test_a_log_comparison_counts_its_traces_once():
    """What Dask and the client count for a log's result: its arrays, a shared time base once."""
    t = np.zeros(100_000)
    entry = LogComparison(
        path=Path("a.csv"),
        label="a",
        t={"coba": t, "rls": t},
        estimates={"coba": np.zeros(100_000)},
        force=np.zeros(50_000, dtype=np.float32),
    )
    traces = 8 * 100_000 * 2 + 4 * 50_000
    assert traces <= sys.getsizeof(entry) < traces + 1000
    assert sys.getsizeof(entry.without_traces()) < 1000

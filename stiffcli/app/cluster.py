"""Per-log work on an existing Dask distributed cluster: ``compare --scheduler tcp://HOST:PORT``
(docs/clusters.md).

The cluster runs the same function on the same tasks as ``--jobs`` does in local processes, and the
results are taken in the order of the tasks, whatever order they finish in, so the outputs are
those of a local run, byte for byte. A worker that is lost (killed, out of memory, its machine gone)
is replaced by the scheduler: the logs it was running go to another worker, up to the scheduler's
``distributed.scheduler.allowed-failures`` times (3 by default); a log that has lost that many workers
is reported with a ``ClusterError``. An error the log itself raises (a bad file) is not retried: it
would fail again.

Dask (``dask`` and ``distributed``, the ``cluster`` extra) is imported only here, when a scheduler is
given.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from stiffcli.config import ClusterOptions
from stiffcli.errors import ClusterError

__all__ = ["run_on_cluster"]

T = TypeVar("T")
R = TypeVar("R")

_ADDRESS_FORM = "tcp://HOST:PORT"


def run_on_cluster(
    tasks: Sequence[T],
    cluster: ClusterOptions,
    take: Callable[[T, Callable[[], R]], None],
    *,
    work: Callable[[T], R],
) -> None:
    """Run ``work(task)`` for every task on the cluster at ``cluster.scheduler`` and call
    ``take(task, result)`` in the order of ``tasks``, where ``result()`` returns what ``work``
    returned or raises what it raised (``ClusterError`` for a log whose workers kept being lost).
    ``work`` and the tasks must pickle, and the workers must import ``work``'s module.

    On an error, or a stop signal, the work still on the cluster is cancelled.

    Raises:
        ClusterError: Dask is not installed, the address is malformed, the scheduler cannot be
            reached within ``cluster.connect_timeout`` seconds, or it went away during the run.
    """
    client = _connect(cluster)
    futures: list[Any] = []
    lost: list[ClusterError] = []  # the scheduler went away: no other log can be done either
    fetched: dict[int, Any] = {}
    try:
        futures = client.map(work, list(tasks), pure=False)  # submitted in order: earlier logs first
        for i, task in enumerate(tasks):
            if i not in fetched:
                fetched.update(_fetch(client, futures, i))
            take(task, lambda i=i: fetched.pop(i) if i in fetched else _result(futures[i], cluster, lost))  # type: ignore[misc]
            fetched.pop(i, None)
            if lost:
                raise lost[0]
            futures[i].release()  # the cluster may forget it: memory stays bounded on the workers
    finally:
        client.cancel([f for f in futures if not f.done()])
        client.close()


_BATCH = 64  # results fetched in one round trip, at most
_BATCH_BYTES = 256 * 2**20  # and no more than this, by the size of the first (one-hour logs: one at a time)


def _fetch(client: Any, futures: list[Any], i: int) -> dict[int, Any]:
    """Once future ``i`` is done, the results of it and of the finished ones right after it, those
    in one round trip (one each costs a round trip per log), as many as ``_BATCH`` and, counted at
    the first one's size, ``_BATCH_BYTES``; nothing where ``i`` failed."""
    from dask.sizeof import sizeof

    try:
        first = futures[i].result()  # waits for it
    except Exception:  # its error is raised again when its log is taken
        return {}
    batch = min(_BATCH, max(1, _BATCH_BYTES // max(1, sizeof(first))))
    stop = i + 1
    while stop < min(len(futures), i + batch) and futures[stop].status == "finished":
        stop += 1
    rest = client.gather(futures[i + 1 : stop]) if stop > i + 1 else []  # none: no round trip
    return {i: first} | dict(zip(range(i + 1, stop), rest, strict=True))


def _connect(cluster: ClusterOptions) -> Any:
    """A client of the scheduler at ``cluster.scheduler``."""
    address = cluster.scheduler
    try:
        from distributed import Client
    except ImportError as err:
        raise ClusterError(
            f"--scheduler needs Dask ({err.name or 'distributed'} is not installed): "
            "pip install 'stiffcli[cluster]', or compare on this machine with --jobs"
        ) from err
    try:
        return Client(address, timeout=cluster.connect_timeout, set_as_default=False)
    except ValueError as err:
        raise ClusterError(f"the Dask scheduler address {address!r} is not of the form {_ADDRESS_FORM}: {err}") from err
    except (OSError, TimeoutError) as err:
        raise ClusterError(
            f"no Dask scheduler answered at {address} within {cluster.connect_timeout:g} s; "
            "check that a dask scheduler runs there and that this machine can reach it "
            "([cluster] connect_timeout sets the wait)"
        ) from err


def _result(future: Any, cluster: ClusterOptions, lost: list[ClusterError]) -> Any:
    """What the future's task returned; a task that kept losing its workers, or a lost scheduler
    (also added to ``lost``), as a ``ClusterError``."""
    from concurrent.futures import CancelledError

    from distributed import KilledWorker

    try:
        return future.result()
    except KilledWorker as err:
        last = getattr(err.last_worker, "address", err.last_worker)
        raise ClusterError(
            f"the Dask workers that ran this log were lost (killed, or out of memory) {err.allowed_failures + 1} "
            f"time(s), as many as the scheduler allows (distributed.scheduler.allowed-failures); the last was {last}"
        ) from err
    except CancelledError as err:
        lost.append(ClusterError(f"the Dask scheduler at {cluster.scheduler} went away before every log was done"))
        raise lost[-1] from err

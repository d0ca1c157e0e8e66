"""Where the work runs: this machine's processes, or an existing dask cluster.

`connect` opens a client to a dask scheduler and yields its ``concurrent.futures`` executor and
its worker threads, refusing, by name, any worker whose numerical code paths are not pinned
(`replication.experiment.codepaths`: such a worker would compute other bytes). `use_scheduler`
makes that cluster the default of this process: every `replication.experiment.engine.run_sweep`
and measuring pass given no executor then runs on it (what a notebook's ``scheduler`` parameter
and ``make reproduce SCHEDULER=tcp://HOST:8786`` do). Where the work runs changes no byte of any
result (``tests/test_cluster.py``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from concurrent.futures import Executor
from typing import Any

__all__ = ["SCHEDULER_TIMEOUT_S", "ClusterError", "connect", "use_scheduler", "default"]

SCHEDULER_TIMEOUT_S = 10
"""How long to wait for a dask scheduler before saying it cannot be reached."""


class ClusterError(Exception):
    """The scheduler cannot be reached, or its workers are refused: said in one line."""


@contextlib.contextmanager
def connect(address: str | None) -> Iterator[tuple[Executor | None, int | None]]:
    """(executor, worker threads) of the dask cluster at `address`, or (None, None) for this
    machine's processes (`address` None or empty). Refuses a cluster with an unpinned worker."""
    if not address:
        yield None, None
        return
    client = _client(address)
    with client:
        _refuse_unpinned(client, address)
        yield client.get_executor(), sum(client.nthreads().values())


def _client(address: str) -> Any:
    from distributed import Client

    try:
        return Client(address, timeout=f"{SCHEDULER_TIMEOUT_S}s")
    except (OSError, TimeoutError) as err:
        raise ClusterError(f"cannot reach the dask scheduler at {address} within "
                           f"{SCHEDULER_TIMEOUT_S} s ({err.__class__.__name__}): is it running, "
                           "and is the address right?") from None


def _refuse_unpinned(client: Any, address: str) -> None:
    from replication.experiment.codepaths import pin

    # a worker that left while it was asked (its connection closed) computes nothing: skipped
    answers = {worker: answer for worker, answer in client.run(pin, on_error="return").items()
               if not isinstance(answer, OSError)}
    for answer in answers.values():
        if isinstance(answer, BaseException):
            raise answer
    unpinned = {worker: problems for worker, problems in answers.items() if problems}
    if unpinned:
        said = "; ".join(f"{w}: {'; '.join(p)}" for w, p in unpinned.items())
        raise ClusterError(f"refused: dask workers without the pinned code paths would compute "
                           f"other numbers ({said}). Start each worker as `env $(python -m "
                           f"replication.experiment.codepaths) dask worker {address}`.")


_DEFAULT: dict[str, Any] = {}
"""The process's default cluster: ``{"address", "client", "executor", "threads"}``, or empty."""


def use_scheduler(address: str | None) -> str:
    """Run every sweep of this process on the dask cluster at `address` from now on (None or
    empty: this machine's processes, as by default). Returns a line saying where the work runs."""
    if not address:
        _close_default()
        return "work runs in this machine's processes"
    if _DEFAULT.get("address") == address:
        return _said()
    client = _client(address)
    try:
        _refuse_unpinned(client, address)
    except ClusterError:
        client.close()
        raise
    _close_default()
    _DEFAULT.update(address=address, client=client, executor=client.get_executor(),
                    threads=sum(client.nthreads().values()))
    return _said()


def _said() -> str:
    return (f"work runs on the dask cluster at {_DEFAULT['address']} "
            f"({_DEFAULT['threads']} worker threads)")


def _close_default() -> None:
    if _DEFAULT:
        _DEFAULT.pop("client").close()
        _DEFAULT.clear()


def default() -> tuple[Executor | None, int | None]:
    """(executor, worker threads) of the process's default cluster (`use_scheduler`), or
    (None, None): this machine's processes."""
    return _DEFAULT.get("executor"), _DEFAULT.get("threads")

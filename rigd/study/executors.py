"""Where a study's rows run: a pool of local processes sized to the cores (default), or a Dask
distributed cluster (`--scheduler tcp://HOST:PORT`). Both run the same pure function
(worker.run_row) on the same arguments, so they give the same records bit for bit; both yield
(key, record) as runs finish, in any order, and a row whose run could not finish yields a
failed record instead of ending the study.
"""

from __future__ import annotations

import itertools
import math
import os
import threading
import uuid
from collections import deque
from typing import Any, Callable, Iterable, Iterator

from ..console import shown
from . import worker
from ..errors import EXIT_DRIVER, EXIT_USAGE, RigdError

Task = tuple[int, tuple[Any, ...]]  # (key, arguments of fn)
DAY_S = 86400.0
SCHEMES = ("tcp", "tls", "ws", "wss")  # Dask's schemes that reach a scheduler in another process


class SchedulerError(RigdError, ConnectionError):
    """No Dask scheduler answers at --scheduler (a link fault, exit 3)."""

    exit_code = EXIT_DRIVER


class AddressError(RigdError, ValueError):
    """--scheduler is not an address a Dask scheduler can have, or Dask's connect timeout is
    not a time (bad input, exit 2)."""

    exit_code = EXIT_USAGE


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class LocalPool:
    """A process pool (concurrent.futures, spawned workers that keep their imports). At most
    2 x workers runs are in flight, so an interrupt loses little. A worker that dies (a crash,
    the OOM killer) breaks the pool: the rows it had in flight are rerun one at a time in a
    fresh pool, and the one that dies alone is recorded as failed."""

    kind = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or cores()
        self._pool: Any = None

    def describe(self) -> str:
        return f"{self.workers} local process{'es' if self.workers != 1 else ''}"

    def _new_pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=worker.init)

    def run(self, fn: Callable[..., dict], tasks: Iterable[Task]) -> Iterator[tuple[int, dict]]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pending, suspects = deque(tasks), deque()
        inflight: dict[Any, Task] = {}
        solo = False  # a suspect is running alone
        while pending or suspects or inflight:
            if self._pool is None:
                self._pool = self._new_pool()
            if suspects and not inflight:
                solo, task = True, suspects.popleft()
                inflight[self._pool.submit(fn, *task[1])] = task
            while not suspects and pending and len(inflight) < 2 * self.workers:
                task = pending.popleft()
                inflight[self._pool.submit(fn, *task[1])] = task
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            broken = False
            for f in done:
                task = inflight.pop(f)
                try:
                    out = f.result()
                except BrokenProcessPool:
                    broken = True
                    if solo:
                        yield task[0], worker.failed("the worker process died running this "
                                                     "row alone (a crash, or out of memory)")
                    else:
                        suspects.append(task)
                    continue
                except Exception as exc:  # run_row catches a run's own; this is the pool's
                    out = worker.failed(f"{type(exc).__name__}: {exc}")
                yield task[0], out
            if broken:
                suspects.extend(inflight.values())  # their results are lost with the pool
                inflight.clear()
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = None
            if not inflight:
                solo = False

    def close(self, cancel: bool = False) -> None:
        """Stop the pool; cancel: now, killing runs in flight (their rows are not recorded)."""
        if self._pool is None:
            return
        if cancel:
            import multiprocessing

            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in multiprocessing.active_children():  # the pool's workers: end them now
                p.terminate()
        else:
            self._pool.shutdown(wait=True)
        self._pool = None


class DaskPool:
    """Rows as tasks on a Dask distributed cluster (rigd installed on every worker). Dask
    reschedules the task of a worker that dies; one that kills allowed-failures workers
    comes back as KilledWorker, recorded as a failed row."""

    kind = "dask"

    def __init__(self, address: str) -> None:
        self.address = check_address(address)
        self._tag = uuid.uuid4().hex[:12]  # task keys unique on a shared scheduler
        self._calls = itertools.count()  # and across run() calls (see run)
        self.client = _connect(address, connect_s())
        self.workers = max(1, sum(w.get("nthreads", 1) for w in
                                  self.client.scheduler_info(n_workers=-1)["workers"].values()))

    def describe(self) -> str:
        return f"Dask scheduler {self.address} ({self.workers} worker threads)"

    def run(self, fn: Callable[..., dict], tasks: Iterable[Task]) -> Iterator[tuple[int, dict]]:
        from distributed import as_completed

        # a key submitted again while the client still holds its released future (the release
        # is applied on the client's event loop, later) returns that future: the last call's
        # result. rigd tune calls run() per trial batch with the same row keys, hence the call.
        call = next(self._calls)
        futures = {}
        for key, args in tasks:
            futures[self.client.submit(fn, *args, pure=False,
                                       key=f"rigd-study-{self._tag}-{call}-{key}")] = key
        self._futures = list(futures)
        for f in as_completed(futures, loop=self.client.loop):
            key = futures.pop(f)
            try:
                yield key, f.result()
            except Exception as exc:  # KilledWorker, a worker's lost connection, ...
                yield key, worker.failed(f"dask: {type(exc).__name__}: {exc}")
            f.release()

    def close(self, cancel: bool = False) -> None:
        if cancel and getattr(self, "_futures", None):
            self.client.cancel(self._futures)
        self.client.close()


def check_address(address: str) -> str:
    """address, if it can name a Dask scheduler: tcp://HOST:PORT (HOST:PORT alone is tcp),
    tls://, ws:// or wss://; AddressError otherwise."""
    from distributed.comm import parse_address

    scheme, where = parse_address(address)
    if scheme not in SCHEMES or not where:
        raise AddressError(f"--scheduler {address!r}: not a Dask scheduler address "
                         f"(tcp://HOST:PORT, or {', '.join(s + '://' for s in SCHEMES[1:])})")
    return address


def connect_s() -> float:
    """The bound on reaching the scheduler and its first answer: Dask's own connect timeout
    (`distributed.comm.timeouts.connect`, 30 s unless a Dask config file or
    $DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT says otherwise)."""
    import dask
    import distributed  # noqa: F401 - its defaults into dask.config
    from dask.utils import parse_timedelta

    raw = dask.config.get("distributed.comm.timeouts.connect")
    try:
        s = float(parse_timedelta(raw, "s"))
    except (ValueError, KeyError, TypeError, OverflowError):
        s = math.nan
    if not 0.0 < s <= DAY_S:  # also NaN
        raise AddressError(f"Dask's distributed.comm.timeouts.connect ({shown(str(raw)[:40])}, "
                           f"from a Dask config file or $DASK_DISTRIBUTED__COMM__TIMEOUTS__"
                           f"CONNECT): not a time between 0 and a day, e.g. 30s")
    return s


def _connect(address: str, timeout_s: float) -> Any:
    """A Client of the scheduler at address, within timeout_s. Dask bounds its connect, not
    the handshake after it: a port that accepts and never speaks would hang Client() for
    ever, so it is made on a daemon thread and abandoned (SchedulerError) past the bound."""
    from distributed import Client

    box: dict[str, Any] = {}

    def make() -> None:
        try:
            box["client"] = Client(address, timeout=f"{timeout_s:g}s", set_as_default=False)
        except Exception as exc:  # OSError, TimeoutError, a refused handshake, ...
            box["error"] = exc

    t = threading.Thread(target=make, name="rigd-dask-connect", daemon=True)
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        raise SchedulerError(f"--scheduler {address}: connected, but no Dask scheduler "
                             f"answered within {timeout_s:g} s")
    if "error" in box:
        exc = box["error"]
        raise SchedulerError(f"--scheduler {address}: no Dask scheduler answers "
                             f"({type(exc).__name__}: {exc})")
    return box["client"]


def executor(scheduler: str | None, jobs: int | None) -> LocalPool | DaskPool:
    """The local pool, or the Dask cluster at `scheduler`."""
    return DaskPool(scheduler) if scheduler else LocalPool(jobs)

"""Executors: one interface that runs independent cells serially, in local processes or on Ray.

Every experiment in pslam is a list of *cells*: a module-level function and one plain-data
argument per cell (a dict or tuple of numbers and strings: a world name, a seed, config
overrides). A worker builds its environment or run from that description itself; a live env, an
agent or a map is never shipped. Since every cell is seeded on its own and the envs are
deterministic given the seed and the actions, where a cell runs does not change its numbers.

* :class:`SerialExecutor` runs the cells in this process, in order (what every command did
  before; progress bars inside the cells are left on).
* :class:`ProcessExecutor` runs them in ``workers`` spawned local processes.
* :class:`RayExecutor` runs each cell as one Ray task (``num_cpus=1``) on a local Ray instance
  (``address="local"``) or a running cluster (``"auto"``, or ``HOST:PORT``). Ray is the optional
  ``ray`` extra: it is imported only here and only when asked for.

All three have :meth:`Executor.imap_unordered`, which yields an :class:`Outcome` per cell as it
finishes, and :meth:`Executor.map`, the results in cell order (an error raised again). At most
``2 × workers`` cells are in flight at once, so a sweep of many cells never holds more than a few
pending results in the driver. A cell that raises an ``Exception`` becomes an outcome with the
error and its traceback (the sweep goes on); ``KeyboardInterrupt`` stops the run, and so does a
local worker process that dies (:class:`WorkerLostError`; a Ray worker that dies fails its cell).
"""
from __future__ import annotations

import os
import pickle
import platform
import resource
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

#: What a user without the extra is told to install.
RAY_INSTALL_HINT = "pip install 'pslam[ray]'"


class RayNotInstalledError(ValueError):
    """``--ray`` was asked for but :mod:`ray` is not importable (a ``ValueError``: one CLI line)."""


@dataclass
class Outcome:
    """One finished cell: ``value`` (or ``error``: ``"Type: message"`` with ``traceback`` and the
    ``exception`` itself where it pickles), its wall time in seconds, and where it ran (``worker``:
    ``host:pid``; ``worker_rss_mb``: that process's peak resident memory so far)."""

    index: int
    value: Any = None
    error: str | None = None
    traceback: str | None = None
    seconds: float = 0.0
    worker: str = ""
    worker_rss_mb: float = 0.0
    exception: BaseException | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.error is None


class WorkerLostError(ChildProcessError):
    """A local worker process died while it ran a cell (killed, out of memory): the pool is broken
    and the run stops (an ``OSError``: one CLI line); the cells recorded before it stay recorded."""


class CellError(RuntimeError):
    """A cell of :meth:`Executor.map` raised; the message names the cell and carries its traceback."""


def peak_rss_mb() -> float:
    """Peak resident memory of this process in MiB (``ru_maxrss``: KiB on Linux, bytes on macOS)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return rss / (1024.0 * 1024.0) if platform.system() == "Darwin" else rss / 1024.0


def current_rss_mb() -> float:
    """Current resident memory of this process in MiB (``/proc/self/statm``; the peak elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / (1024.0 * 1024.0)
    except (OSError, ValueError, IndexError):
        return peak_rss_mb()


def run_cell(fn: Callable, arg, index: int = 0) -> Outcome:
    """Run ``fn(arg)`` and wrap the result or the ``Exception`` it raised (the worker side of
    every executor)."""
    t0 = time.perf_counter()
    out = Outcome(index, worker=f"{platform.node()}:{os.getpid()}")
    try:
        out.value = fn(arg)
    except Exception as e:                      # recorded, the sweep goes on; KeyboardInterrupt stops it
        out.error = f"{type(e).__name__}: {e}"
        out.traceback = traceback.format_exc()
        try:                                    # sent back only if it survives the trip
            out.exception = pickle.loads(pickle.dumps(e))
        except Exception:
            out.exception = None
    out.seconds = time.perf_counter() - t0
    out.worker_rss_mb = round(peak_rss_mb(), 1)
    return out


@dataclass
class Executor:
    """Base of the executors: ``workers`` cells at a time; ``name`` for logs and result files."""

    workers: int = 1
    name: str = field(default="serial", init=False)

    def imap_unordered(self, fn: Callable, args: Iterable) -> Iterator[Outcome]:
        """Yield the :class:`Outcome` of ``fn(arg)`` for every ``arg``, as each finishes
        (``Outcome.index``: the position in ``args``)."""
        raise NotImplementedError

    def map(self, fn: Callable, args: Iterable, progress: str | None = None) -> list:
        """``[fn(arg) for arg in args]`` on this executor, in order; the first failed cell raises
        its exception again (:class:`CellError` when it could not be sent back). ``progress``: a
        tqdm bar of that title over the cells (parallel executors only: serial cells show their own)."""
        args = list(args)
        values: list = [None] * len(args)
        bar = None
        if progress and self.parallel:
            from tqdm import tqdm
            bar = tqdm(total=len(args), desc=f"{progress} ({self.name})", unit="cell")
        try:
            for o in self.imap_unordered(fn, args):
                if not o.ok:                    # the cell's own exception, as a serial run raises it
                    if o.exception is not None:
                        raise o.exception
                    raise CellError(f"cell {o.index} ({args[o.index]!r}) failed: {o.error}\n{o.traceback}")
                values[o.index] = o.value
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        return values

    @property
    def parallel(self) -> bool:
        """Whether cells run outside this process (then they show no progress bars of their own)."""
        return not isinstance(self, SerialExecutor)

    def close(self) -> None:
        """Release the workers (processes; a Ray instance this executor started)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class SerialExecutor(Executor):
    """The cells one after the other in this process (exactly the commands' old loops)."""

    def imap_unordered(self, fn, args):
        for i, a in enumerate(args):
            yield run_cell(fn, a, i)


#: Thread-pool variables of the numeric libraries, set to 1 in every worker (as Ray does).
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def worker_init(parent_pid: int) -> None:
    """Worker start-up: one BLAS / OpenMP / numba thread per worker process, unless the user set
    one, so that ``workers`` processes use ``workers`` cores and do not oversubscribe them (this
    runs before the worker imports numpy: this module imports only the standard library); and a
    watchdog that ends the worker when the driver is gone (``kill -9`` of a sweep would otherwise
    leave its workers waiting for cells forever)."""
    import threading

    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="pslam-parent-watchdog", daemon=True).start()


def _bounded(submit: Callable, wait_one: Callable, args: Iterable, limit: int) -> Iterator[Outcome]:
    """Keep at most ``limit`` cells in flight: ``submit(index, arg)`` returns a handle,
    ``wait_one(handles)`` removes one finished handle from the set and returns its outcome."""
    pending: set = set()
    for i, a in enumerate(args):
        pending.add(submit(i, a))
        while len(pending) >= limit:
            yield wait_one(pending)
    while pending:
        yield wait_one(pending)


@dataclass
class ProcessExecutor(Executor):
    """``workers`` local processes (``spawn``: no state inherited from the driver)."""

    def __post_init__(self):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.name = f"{self.workers} processes"
        self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                         initializer=worker_init, initargs=(os.getpid(),))

    def imap_unordered(self, fn, args):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        def wait_one(pending):
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            f = next(iter(done))
            pending.discard(f)
            try:
                return f.result()
            except BrokenProcessPool as e:
                raise WorkerLostError(f"a worker process died while running a cell (killed, or out of memory: "
                                      f"fewer --workers need less): {e}") from None

        yield from _bounded(lambda i, a: self._pool.submit(run_cell, fn, a, i), wait_one, args, 2 * self.workers)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def import_ray():
    """The :mod:`ray` module, or :class:`RayNotInstalledError` naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise RayNotInstalledError(f"--ray needs Ray, which is not installed: {RAY_INSTALL_HINT}") from None
    return ray


@dataclass
class RayExecutor(Executor):
    """One Ray task per cell. ``address``: ``"local"`` starts a private local instance with
    ``workers`` CPUs (shut down by :meth:`close`); ``"auto"`` joins the cluster this machine is part
    of (``ray start``); any other string is a cluster address. On a cluster, ``workers`` only bounds
    the cells in flight (``0``: the cluster's CPU count); every node needs pslam installed."""

    address: str = "local"

    def __post_init__(self):
        ray = import_ray()
        self._started = False
        if not ray.is_initialized():
            if self.address == "local":
                ray.init(num_cpus=max(1, self.workers), include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=self.address, log_to_driver=False)
            self._started = True
        if self.workers < 1:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self.name = f"ray {self.address} ({self.workers} workers)"
        self._remote = ray.remote(num_cpus=1, max_retries=0)(run_cell)

    def imap_unordered(self, fn, args):
        import ray

        fn_ref = ray.put(fn)
        index: dict = {}

        def submit(i, a):
            ref = self._remote.remote(fn_ref, a, i)
            index[ref] = i
            return ref

        def wait_one(pending):
            done, _ = ray.wait(list(pending), num_returns=1)
            ref = done[0]
            pending.discard(ref)
            i = index.pop(ref)
            try:
                return ray.get(ref)
            except ray.exceptions.RayError as e:      # the worker died (node lost, out of memory): this cell failed
                return Outcome(i, error=f"{type(e).__name__}: {str(e).splitlines()[0]}", traceback=str(e))

        yield from _bounded(submit, wait_one, args, 2 * self.workers)

    def close(self) -> None:
        if self._started:
            import ray
            ray.shutdown()
            self._started = False


def make_executor(workers: int | None = None, ray: str | None = None) -> Executor:
    """The executor the ``--workers N`` / ``--ray ADDRESS`` options ask for: Ray when ``ray`` is
    given (``workers``: the local instance's CPUs, default this machine's; on a cluster the cells in
    flight, default the cluster's CPUs), else local processes when ``workers`` > 1, else serial.
    ``ValueError`` for ``workers`` < 1."""
    if workers is not None and int(workers) < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if ray:
        default = (os.cpu_count() or 1) if ray == "local" else 0
        return RayExecutor(workers=default if workers is None else int(workers), address=ray)
    workers = 1 if workers is None else int(workers)
    return ProcessExecutor(workers=workers) if workers > 1 else SerialExecutor()


def add_executor_options(parser) -> None:
    """Add ``--workers N`` and ``--ray ADDRESS`` to an argparse ``parser`` (the options every
    experiment command shares; :func:`make_executor` reads them)."""
    parser.add_argument("--workers", type=int, default=None,
                        help="run the cells (episodes, runs) in this many local processes (default: 1, serial; "
                             "with --ray local: that many CPUs, default all)")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run the cells as Ray tasks: 'local' (a private instance with --workers CPUs), "
                             f"'auto' (the cluster of `ray start`) or HOST:PORT; needs {RAY_INSTALL_HINT}")

"""The loop-closing back end's work in a child process, beside the filter.

:class:`~pslam.agent.slam.graph_backend.GraphBackend` reads what it needs from the filter in the
caller's process (the best particle's increment) and hands the rest of each scan's work (node,
submap bookkeeping, loop-closure search, optimisation) to a :class:`BackendWorker`: a forked child
process that holds its own copy of the back end and applies the calls in order, as Cartographer runs
its global SLAM beside the local SLAM. The filter waits for it only while the pipe is full;
:meth:`BackendWorker.state` brings the child's back end state back (the caller's back end takes it
over), so the result is the same as doing the work in line, bit for bit. A threaded version of the
same design (one worker thread; the numba kernels release the GIL) gained little: the two halves'
Python code took turns on the GIL (intel, 30 particles, 2 cores, four alternated runs: 13.2-15.6
ms/scan against 14.2-17.9 in line, and 3-5 ms/scan more CPU time in three of them).

A child process needs Linux's ``fork`` (macOS has it, but forking there can crash system
libraries, which is why Python spawns by default there), a caller that may have children (not a
daemonic ``multiprocessing`` worker) and one whose threads do not make forking unsafe (not a Ray
worker): :func:`can_fork` says; otherwise the back end works in line.
"""
from __future__ import annotations

import multiprocessing as mp
import sys
import traceback


def can_fork() -> bool:
    """Whether this process can fork a back-end worker: Linux, not a daemonic ``multiprocessing``
    worker, and Ray (whose worker threads a fork would copy in an unknown state) not running in it."""
    if not sys.platform.startswith("linux") or mp.current_process().daemon:
        return False
    ray = sys.modules.get("ray")
    return not (ray is not None and getattr(ray, "is_initialized", lambda: False)())


def _serve(backend, conn) -> None:
    """The child: apply ``(method name, args)`` messages to ``backend`` in order; answer ``state``
    with the back end's picklable state (or the first error's traceback); ``stop`` ends."""
    error = None
    while True:
        try:
            msg = conn.recv()
        except EOFError:                      # the caller is gone
            return
        if msg[0] == "stop":
            return
        if msg[0] == "state":
            conn.send(("error", error) if error else ("ok", backend.__getstate__()))
            continue
        if error is None:
            try:
                getattr(backend, msg[0])(*msg[1])
            except BaseException:             # reported at the next state request
                error = traceback.format_exc()


class BackendWorker:
    """A forked child that applies a back end's calls (:func:`_serve`). ``backend``: the caller's
    back end as it is now (the child starts from a copy of it)."""

    def __init__(self, backend):
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(backend, child), name="pslam-backend", daemon=True)
        self._proc.start()
        child.close()

    def submit(self, method: str, args: tuple) -> None:
        """Queue ``backend.method(*args)`` in the child (blocks only while the pipe is full)."""
        try:
            self._conn.send((method, args))
        except (BrokenPipeError, ConnectionResetError):
            raise self._died() from None

    def state(self) -> dict:
        """The child's back end state once every queued call is done (``RuntimeError`` with the
        child's traceback if a call failed, or if the child died)."""
        try:
            self._conn.send(("state",))
            status, payload = self._conn.recv()
        except (EOFError, BrokenPipeError, ConnectionResetError):
            raise self._died() from None
        if status == "error":
            self.stop()
            raise RuntimeError(f"the loop-closing back end failed in its worker process:\n{payload}")
        return payload

    def stop(self) -> None:
        """End the child (idempotent)."""
        if self._proc is None:
            return
        try:
            self._conn.send(("stop",))
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass
        self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()
        self._conn.close()
        self._proc = None

    def _died(self) -> RuntimeError:
        """The error for a child that is gone (after cleaning up after it)."""
        self._proc.join(timeout=1)
        code = self._proc.exitcode
        self.stop()
        return RuntimeError(f"the loop-closing back end's worker process exited unexpectedly (exit code {code})")

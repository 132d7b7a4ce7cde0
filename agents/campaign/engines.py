"""Where a campaign's runs execute: a local pool of processes, or a Dask distributed cluster.

Both engines take the same `RunTask`s, call the same function on them
(`execute_run` unless told otherwise) and yield ``(task, outcome)`` as runs
finish, in any order, until every task is done or ``stop`` is set. An outcome
is a plain dict: ``metrics`` (the metrics.json document) and ``series``
(series.json) of a run that finished, else ``error`` (one line) and
``traceback``; always ``run_s`` (wall time of the run in its worker, s) and
``host``; from `LocalEngine` also ``slot_s``, the wall time from starting the
run's process to holding its outcome (s), so ``slot_s - run_s`` is what the
engine added (the fork, handing the task over and the outcome back). The run
itself writes nothing: the coordinator writes the run folder, so a cluster's
workers need no shared file system.

`LocalEngine` starts every run in a fresh process (the ``forkserver`` start
method, modules preloaded once, so a run costs a fork rather than an
interpreter start), at most ``jobs`` at a time. A run that raises is an error
outcome; a process that dies (a crash, a kill) is one too, and the others go
on. `DaskEngine` submits the runs to a scheduler (``tcp://HOST:8786``); a
worker that dies is the scheduler's to retry, and a run it gives up on
(``KilledWorker``) is an error outcome. Each run's simulator opens its own
Zenoh sessions on loopback ports of its own (`agents.runner`), so runs side
by side on one machine never see each other.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import socket
import sys
import threading
import time
import traceback
import uuid
from collections import deque
from collections.abc import Callable, Iterable, Iterator

from swarm_relnav.errors import ConfigError
from swarm_relnav.sim.metrics import build_series

from .plan import RunTask, load_task

__all__ = ["execute_run", "failure", "LocalEngine", "DaskEngine"]

RunFn = Callable[[RunTask], dict]
_POLL_S = 0.2


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split()) or '(no message)'}"


def failure(error: str, tb: str | None = None, run_s: float | None = None) -> dict:
    """The outcome of a run that did not finish."""
    return {"metrics": None, "series": None, "error": error, "traceback": tb, "run_s": run_s,
            "host": socket.gethostname()}


def execute_run(task: RunTask) -> dict:
    """Load, check and run one task in this process (no files written); its outcome dict."""
    from ..runner import SwarmRunner

    t0 = time.perf_counter()
    try:
        sc = load_task(task)
        runner = SwarmRunner(sc, task.seed, None, trace=False)
        result = runner.run()
        return {"metrics": result.metrics, "series": build_series(runner.uav_metrics),
                "error": None, "traceback": None, "run_s": time.perf_counter() - t0,
                "host": socket.gethostname()}
    except Exception as exc:
        return failure(_one_line(exc), traceback.format_exc(), time.perf_counter() - t0)


def _agents_dir() -> str:
    import agents

    return os.path.dirname(os.path.abspath(agents.__file__))


def _child_main(run_fn: RunFn, task: RunTask, conn, agents_dir: str) -> None:
    # The coordinator handles Ctrl-C (it reaches the whole process group) and ends the runs.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        if _agents_dir() != agents_dir:
            raise RuntimeError(f"the worker runs agents from {_agents_dir()}, the campaign "
                               f"from {agents_dir}")
        outcome = run_fn(task)
    except Exception as exc:
        outcome = failure(_one_line(exc), traceback.format_exc())
    conn.send(outcome)
    conn.close()


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        return f"worker process died ({signal.Signals(-exitcode).name})"
    return f"worker process exited with code {exitcode} without a result"


def _start_forkserver() -> None:
    """Start the fork server (if not running) with this process's import path.

    The fork server is a fresh interpreter; it imports its preloaded modules before it
    would apply the ``sys.path`` it is handed, so it gets this process's path through
    ``PYTHONPATH`` and imports the same code as the coordinator (not, say, another
    installed copy of the package).
    """
    from multiprocessing import forkserver

    saved = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(os.path.abspath(p or os.curdir)
                                               for p in sys.path if os.path.isdir(p or os.curdir))
    try:
        forkserver.ensure_running()
    finally:
        if saved is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = saved


class LocalEngine:
    """At most ``jobs`` runs at a time, each in a process of its own (module docstring)."""

    def __init__(self, jobs: int, run_fn: RunFn = execute_run) -> None:
        if jobs < 1:
            raise ConfigError(f"--jobs must be >= 1, got {jobs}")
        self.jobs = jobs
        self.run_fn = run_fn
        self._ctx = multiprocessing.get_context("forkserver")
        # A child re-runs a main script (the console script imports agents.cli): preloaded,
        # its imports cost nothing.
        self._ctx.set_forkserver_preload(["agents.runner", "agents.cli", __name__])

    def describe(self) -> dict:
        return {"engine": "local", "jobs": self.jobs}

    def close(self) -> None:
        """Nothing to release: every run's process ends with its run."""

    def results(self, tasks: Iterable[RunTask], stop: threading.Event
                ) -> Iterator[tuple[RunTask, dict]]:
        pending = deque(tasks)
        if not pending:
            return
        running: dict = {}          # connection -> (process, task, start time)
        _start_forkserver()
        agents_dir = _agents_dir()
        try:
            while pending or running:
                while pending and len(running) < self.jobs and not stop.is_set():
                    task = pending.popleft()
                    recv, send = self._ctx.Pipe(duplex=False)
                    proc = self._ctx.Process(target=_child_main,
                                             args=(self.run_fn, task, send, agents_dir),
                                             name=f"run-{task.name}", daemon=True)
                    t_start = time.perf_counter()
                    proc.start()
                    send.close()
                    running[recv] = (proc, task, t_start)
                if stop.is_set():
                    return
                by_sentinel = {p.sentinel: c for c, (p, _, _) in running.items()}
                ready = multiprocessing.connection.wait([*running, *by_sentinel], _POLL_S)
                for conn in {by_sentinel.get(r, r) for r in ready}:
                    proc, task, t_start = running.pop(conn)
                    outcome = self._collect(conn, proc)
                    outcome["slot_s"] = time.perf_counter() - t_start
                    yield task, outcome
        finally:
            for conn, (proc, _, _) in running.items():
                proc.terminate()
                proc.join(5.0)
                conn.close()

    @staticmethod
    def _collect(conn, proc) -> dict:
        try:
            outcome = conn.recv() if conn.poll() else None
        except (EOFError, OSError):
            outcome = None
        conn.close()
        proc.join(10.0)
        if outcome is None:
            if proc.is_alive():
                proc.kill()
                proc.join()
            return failure(_death(proc.exitcode))
        return outcome


class DaskEngine:
    """Runs submitted to a Dask distributed scheduler (module docstring)."""

    def __init__(self, address: str, run_fn: RunFn = execute_run) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ConfigError("--cluster needs Dask's distributed package: "
                              "pip install 'swarm-relnav[cluster]'") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--cluster {address}: cannot reach the scheduler: {exc}") from None
        self.address = address
        self.run_fn = run_fn

    def describe(self) -> dict:
        workers = self.client.scheduler_info().get("workers", {})
        return {"engine": "dask", "cluster": self.address, "workers": len(workers)}

    def results(self, tasks: Iterable[RunTask], stop: threading.Event
                ) -> Iterator[tuple[RunTask, dict]]:
        futures = {self.client.submit(self.run_fn, t, pure=False,
                                      key=f"swarm-relnav-{t.name}-{uuid.uuid4().hex[:8]}"): t
                   for t in tasks}
        remaining = set(futures)
        try:
            while remaining and not stop.is_set():
                done = [f for f in remaining if f.done()]
                if not done:
                    stop.wait(_POLL_S)
                    continue
                for f in done:
                    remaining.discard(f)
                    if f.status == "finished":
                        outcome = f.result()
                    else:
                        exc = f.exception()
                        outcome = failure(_one_line(exc))
                    f.release()
                    yield futures[f], outcome
        finally:
            if remaining:
                self.client.cancel(list(remaining))

    def close(self) -> None:
        self.client.close()

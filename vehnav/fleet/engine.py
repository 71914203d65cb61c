"""The engine that runs many independent tasks (drives, bench seeds): in this process, or on
a Dask cluster (`dask.distributed`, the optional extra ``vehnav[fleet]``).

Both engines have one interface, ``engine.run(fn, tasks, names, on_event)``, which calls
``fn(task, emit)`` for every task and yields ``(index, result, exception)`` as each one
finishes (in completion order). ``emit(payload)`` inside a task sends a small picklable
payload (a progress report) to ``on_event(index, payload)`` in the calling process: directly
in `SerialEngine`, through the scheduler's event log (``Worker.log_event`` /
``Client.subscribe_topic``) in `DaskEngine`. Payloads may arrive after their task has
finished; ``on_event`` must ignore those it no longer needs.

`DaskEngine` starts a `distributed.LocalCluster` (one single-threaded worker process per
core: the estimators are CPU-bound Python) or connects to an existing scheduler; the workers
need vehnav installed and every path of the tasks readable (and the outputs writable).
"""

from __future__ import annotations

import importlib.util
import os
import uuid
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

EmitFn = Callable[[Any], None]
TaskFn = Callable[[Any, EmitFn], Any]
OnEvent = Callable[[int, Any], None]
Outcome = tuple[int, Any, "BaseException | None"]

INSTALL_HINT = "pip install 'vehnav[fleet]'"


class EngineError(ValueError):
    """The engine cannot start: Dask missing, a scheduler that does not answer (one line)."""


class SerialEngine:
    """Every task in this process, one after the other (no Dask; callables need not pickle)."""

    description = "serial, in this process"
    dashboard_link: str | None = None

    def __enter__(self) -> "SerialEngine":
        return self

    def __exit__(self, *exc) -> None:
        return None

    def run(self, fn: TaskFn, tasks: Sequence, names: Sequence[str] | None = None,
            on_event: OnEvent | None = None) -> Iterator[Outcome]:
        """``fn(task, emit)`` for each task in order: yields ``(index, result, None)``, or
        ``(index, None, exception)`` when ``fn`` raised an ``Exception``."""
        for i, task in enumerate(tasks):
            def emit(payload, i=i):
                if on_event is not None:
                    on_event(i, payload)
            try:
                result = fn(task, emit)
            except Exception as exc:         # noqa: BLE001 -- handed to the caller with its index
                yield i, None, exc
                continue
            yield i, result, None


QUIET_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,         # the statistical profiler: a stack sample every 10 ms
    "distributed.admin.tick.interval": "1s",             # the event loop's liveness tick (default 20 ms)
    "distributed.admin.system-monitor.interval": "5s",   # CPU / memory sampling (default 500 ms)
}
"""Dask settings of the local cluster's workers when `ClusterSpec.quiet_workers`: each of
these wakes the worker's event loop, which must take the GIL from the estimator's thread.
Measured on this 2-core machine (1 worker, the paper drive's batch S1 twice, load ~6-7,
two runs each): 15.1 / 15.3 s process CPU with Dask's defaults, 11.9 / 12.6 s with these
(one solve in a plain process: 5.7-6.3 s)."""


@dataclass(frozen=True)
class ClusterSpec:
    """Where `DaskEngine` runs: ``scheduler`` an address (``tcp://HOST:PORT``) of a running
    cluster, or None for a `distributed.LocalCluster` of ``n_workers`` processes (None: one
    per core) with one thread each. ``dashboard_address``: the local cluster's dashboard
    (``":8787"``; None: no dashboard). ``quiet_workers``: the local workers run with
    `QUIET_WORKER_CONFIG` (an existing cluster's workers keep their own settings)."""

    scheduler: str | None = None
    n_workers: int | None = None
    dashboard_address: str | None = ":8787"
    connect_timeout_s: float = 10.0
    quiet_workers: bool = True


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                   # not on Linux
        return os.cpu_count() or 1


def _on_worker(fn: TaskFn, task, topic: str, index: int):
    """Runs on a Dask worker: ``fn(task, emit)`` with ``emit`` posting to the event ``topic``."""
    from distributed import get_worker

    worker = get_worker()

    def emit(payload) -> None:
        worker.log_event(topic, {"index": index, "payload": payload})
    return fn(task, emit)


class DaskEngine:
    """Tasks on a Dask cluster (`ClusterSpec`); a context manager that starts (or connects
    to) the cluster and shuts down what it started."""

    def __init__(self, spec: ClusterSpec = ClusterSpec()):
        self.spec = spec
        self.client = None
        self._cluster = None

    @property
    def description(self) -> str:
        if self.client is None:
            return "dask (not started)"
        n = len(self.client.scheduler_info().get("workers", {}))
        where = self.spec.scheduler or "a local cluster"
        return f"dask on {where}, {n} worker{'s' if n != 1 else ''}"

    @property
    def dashboard_link(self) -> str | None:
        """The dashboard's address, when it has one that shows the tasks (the local cluster's
        needs bokeh; an existing scheduler's is printed as it announces it)."""
        if self.client is None:
            return None
        if self.spec.scheduler is None and (self.spec.dashboard_address is None
                                            or importlib.util.find_spec("bokeh") is None):
            return None
        try:
            if "dashboard" not in self.client.scheduler_info().get("services", {}):
                return None                  # e.g. `dask scheduler --no-dashboard`
            return self.client.dashboard_link
        except Exception:                    # noqa: BLE001 -- no dashboard service
            return None

    def __enter__(self) -> "DaskEngine":
        try:
            import distributed
        except ImportError:
            raise EngineError(f"running drives on Dask needs dask.distributed: {INSTALL_HINT}") from None
        if self.spec.scheduler:
            try:
                self.client = distributed.Client(self.spec.scheduler, timeout=self.spec.connect_timeout_s)
            except (OSError, TimeoutError) as exc:
                raise EngineError(f"--scheduler {self.spec.scheduler}: no Dask scheduler answered within "
                                  f"{self.spec.connect_timeout_s:g} s ({type(exc).__name__}: {exc})") from None
            return self
        import dask

        n = self.spec.n_workers or usable_cores()
        dash = self.spec.dashboard_address if importlib.util.find_spec("bokeh") else None
        with dask.config.set(QUIET_WORKER_CONFIG if self.spec.quiet_workers else {}):   # the nannies copy it
            self._cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                     dashboard_address=dash)
        self.client = distributed.Client(self._cluster)
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        self.client = self._cluster = None

    def run(self, fn: TaskFn, tasks: Sequence, names: Sequence[str] | None = None,
            on_event: OnEvent | None = None) -> Iterator[Outcome]:
        """Submit every task (``fn`` and the tasks must pickle; ``names`` become the task keys
        on the dashboard) and yield ``(index, result, exception)`` as they finish. Closing the
        iterator early cancels the tasks not yet finished."""
        from distributed import as_completed

        if self.client is None:
            raise RuntimeError("DaskEngine.run outside its 'with' block")
        run_id = uuid.uuid4().hex[:8]
        topic = f"vehnav-{run_id}"
        if on_event is not None:
            def handler(event) -> None:
                msg = event[1]
                on_event(int(msg["index"]), msg["payload"])
            self.client.subscribe_topic(topic, handler)
        names = list(names) if names is not None else [f"task{i}" for i in range(len(tasks))]
        futures = [self.client.submit(_on_worker, fn, task, topic, i, key=f"vehnav-{name}-{run_id}", pure=False)
                   for i, (task, name) in enumerate(zip(tasks, names))]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except Exception as exc:     # noqa: BLE001 -- a task's or a worker's failure
                    yield index[fut.key], None, exc
                    continue
                yield index[fut.key], result, None
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:
                self.client.cancel(pending)
            if on_event is not None:
                self.client.unsubscribe_topic(topic)


def open_engine(spec: ClusterSpec | None) -> SerialEngine | DaskEngine:
    """`SerialEngine` for None, else a `DaskEngine` on ``spec`` (enter it with ``with``)."""
    return SerialEngine() if spec is None else DaskEngine(spec)

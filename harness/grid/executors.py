"""Executors: where a grid's cells run (local worker processes, or Ray tasks).

Workers never touch the tracking store. A worker runs a *task* (a tuple of
cells: one, or with ``--vectorize-seeds`` several seeds of one cell trained
in lockstep) and reports everything as events (``Started``, ``TrackerCall``,
``Progress``, ``Done``) that the executor hands, in order per cell, to the grid process,
which is the only writer of the store (see harness/grid/orchestrator.py). So
SQLite's "database is locked" cannot lose a metric however many workers run.

A cell that raises is reported ``Done(error=traceback)``; a worker that dies
(segfault, OOM kill) is noticed by the executor, which reports the cell it
was running as failed and runs the rest of that task elsewhere.
"""

from __future__ import annotations

import abc
import importlib
import logging
import multiprocessing as mp
import os
import signal
import socket
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any, Protocol

from harness.grid.spec import Cell
from harness.threads import one_torch_thread

log = logging.getLogger(__name__)

# -- the protocol between workers and the grid process ---------------------------------------------


@dataclass(frozen=True)
class Task:
    """What one worker runs in one go: cells in order, after importing ``imports``."""

    cells: tuple[Cell, ...]
    """One cell, or (``vectorized``) several seeds of one cell."""
    imports: tuple[str, ...] = ()
    """Modules that register custom envs or agents (the grid's ``imports``)."""
    vectorized: bool = False
    """Train the cells (seeds of one cell) together in lockstep, their updates batched."""


@dataclass(frozen=True)
class Started:
    key: str
    """The cell's cell_key."""
    worker: str
    """host:pid of the worker that runs it."""


@dataclass(frozen=True)
class TrackerCall:
    """One Tracker call of a running cell, replayed by the grid process onto the cell's MLflow run."""

    key: str
    method: str
    """set_tags, log_params, log_metrics, log_text or log_bytes (a file's name, content, folder)."""
    args: tuple[Any, ...]


@dataclass(frozen=True)
class Progress:
    key: str
    episode: int
    env_steps: int
    """Training env steps of this cell so far."""


@dataclass(frozen=True)
class Done:
    key: str
    error: str | None
    """None: finished; else the traceback (or why the worker died)."""
    seconds: float


Event = Started | TrackerCall | Progress | Done
EventSink = Callable[[Event], None]


class EventTracker:
    """The Tracker protocol, as events: what a worker hands to ``harness.loop.train``."""

    def __init__(self, key: str, emit: EventSink) -> None:
        self.key, self.emit = key, emit

    def set_tags(self, tags: dict[str, str]) -> None:
        self.emit(TrackerCall(self.key, "set_tags", (dict(tags),)))

    def log_params(self, params: dict[str, Any]) -> None:
        self.emit(TrackerCall(self.key, "log_params", (dict(params),)))

    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        self.emit(TrackerCall(self.key, "log_metrics", ({k: float(v) for k, v in metrics.items()}, int(step))))

    def log_text(self, text: str, artifact_file: str) -> None:
        self.emit(TrackerCall(self.key, "log_text", (text, artifact_file)))

    def log_file(self, path: Path, artifact_path: str | None = None) -> None:
        # The loop deletes its temporary file right after this call: send the bytes.
        self.emit(TrackerCall(self.key, "log_bytes", (Path(path).name, Path(path).read_bytes(), artifact_path)))


class ParentGone(BaseException):
    """The grid process died; a worker stops rather than train for nobody (not an Exception: not a cell failure)."""


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_task(task: Task, emit: EventSink, alive: Callable[[], bool] = lambda: True) -> None:
    """Run a task's cells, reporting through ``emit``; never raises for a cell."""
    import_error = _import_modules(task.imports)
    if task.vectorized and len(task.cells) > 1 and not import_error:
        _run_cells(task.cells, emit, alive)
        return
    for cell in task.cells:
        if import_error:
            emit(Started(cell.key, worker_id()))
            emit(Done(cell.key, import_error, 0.0))
        else:
            _run_cells([cell], emit, alive)


def _import_modules(modules: Sequence[str]) -> str | None:
    """Import a grid's modules (custom envs or agents); the traceback if one fails."""
    try:
        for module in modules:
            importlib.import_module(module)
    except Exception:
        return traceback.format_exc()
    return None


def _run_cells(cells: Sequence[Cell], emit: EventSink, alive: Callable[[], bool]) -> None:
    """Train one cell, or several seeds in lockstep in this process (an error in one fails them all)."""
    from harness.loop import train, train_seeds  # torch: in the worker, after one_torch_thread() (_worker_main)

    keys = [cell.key for cell in cells]
    start = time.perf_counter()
    for key in keys:
        emit(Started(key, worker_id()))

    def on_episode(i: int, record) -> None:
        emit(Progress(keys[i], record.episode, record.env_steps))
        if not alive():
            raise ParentGone

    error = None
    try:
        # Resolved here, on the worker's machine: its device and precision are checked where they compute.
        if len(cells) == 1:
            train(cells[0].config.resolve(), EventTracker(keys[0], emit), on_episode=partial(on_episode, 0))
        else:
            train_seeds([cell.config.resolve() for cell in cells], [EventTracker(k, emit) for k in keys],
                        on_episode=on_episode)
    except Exception:
        error = traceback.format_exc()
    for key in keys:
        emit(Done(key, error, time.perf_counter() - start))


class TaskSource(Protocol):
    """Where an executor takes its tasks from as workers come free: a grid's fixed list (``TaskQueue``),
    or a study that makes a trial's next seed once the one before it is in (harness/study/engine.py)."""

    def next_task(self) -> Task | None:
        """The next task to run now, or None: none now (the executor asks again after the next event)
        or none ever (``exhausted``)."""
        ...

    def requeue(self, task: Task) -> None:
        """Take back the cells a dead worker never started (they run first, elsewhere)."""
        ...

    @property
    def exhausted(self) -> bool:
        """No task is left and none will come."""
        ...


class TaskQueue:
    """A fixed list of tasks, run in order (a grid's cells)."""

    def __init__(self, tasks: Iterable[Task]) -> None:
        self.pending = deque(tasks)

    def next_task(self) -> Task | None:
        return self.pending.popleft() if self.pending else None

    def requeue(self, task: Task) -> None:
        self.pending.appendleft(task)

    @property
    def exhausted(self) -> bool:
        return not self.pending


def as_source(tasks: Sequence[Task] | TaskSource) -> TaskSource:
    return TaskQueue(tasks) if isinstance(tasks, Sequence) else tasks


class Ticker:
    """The ``on_tick`` of a process that drives an executor (a grid, a study), between two events: a stop request
    (a signal handler's flag) raises KeyboardInterrupt there, never in the middle of a store write, and every
    ``every`` seconds ``beat`` says the process is alive (the grid's parent run, the study's trials)."""

    def __init__(self, stop_requested: Callable[[], bool], beat: Callable[[], None], every: float) -> None:
        self.stop_requested, self.beat, self.every = stop_requested, beat, every
        self.last_beat = time.monotonic()

    def tick(self) -> None:
        if self.stop_requested():
            raise KeyboardInterrupt
        if time.monotonic() - self.last_beat >= self.every:
            self.beat_now()

    def beat_now(self) -> None:
        """Beat now (after a stall, before a check that takes silence for death), and count from here."""
        self.beat()
        self.last_beat = time.monotonic()


class ExecutorError(RuntimeError):
    """The executor cannot start (Ray missing, cluster unreachable); one line."""


class Executor(abc.ABC):
    """Runs tasks on ``workers`` parallel workers and streams their events to the caller."""

    workers: int
    kind: str = ""
    """local or ray (recorded on the parent run)."""

    @abc.abstractmethod
    def run(self, tasks: Sequence[Task] | TaskSource, on_event: EventSink, on_tick: Callable[[], None]) -> None:
        """Run every task; call ``on_event`` in this thread for each event (in order per cell) and
        ``on_tick`` about twice a second. A cell whose worker died gets a ``Done`` with the reason.
        On KeyboardInterrupt the workers are stopped and the interrupt re-raised.

        A ``TaskSource`` is asked for a task whenever a worker is free; the run ends when it is
        exhausted, or when no task is running and it has none to give (nothing could make one)."""


#: Times a cell whose worker died before starting it goes back to the source; the next such death fails it. A worker
#: that dies before any cell starts (an import that kills the process, a node that cannot start one) would otherwise
#: be handed the same cell for ever.
REQUEUES = 1


class _Ledger:
    """Which cells of which tasks have started and finished: what to report when a worker dies."""

    def __init__(self) -> None:
        self.started: dict[str, float] = {}
        self.done: set[str] = set()
        self.requeued: dict[str, int] = {}

    def see(self, event: Event) -> None:
        if isinstance(event, Started):
            self.started[event.key] = time.perf_counter()
        elif isinstance(event, Done):
            self.done.add(event.key)

    def salvage(self, task: Task, death: str, on_event: EventSink) -> Task | None:
        """Fail the cell that was running, return the cells that never started (to run elsewhere), and fail
        those whose workers died before starting them more than ``REQUEUES`` times. ``death``: what happened."""
        left = []
        for cell in task.cells:
            if cell.key in self.done:
                continue
            if cell.key in self.started:
                self._fail(cell.key, f"{death} while running this cell",
                           time.perf_counter() - self.started[cell.key], on_event)
            elif (deaths := self.requeued.get(cell.key, 0)) >= REQUEUES:
                self._fail(cell.key, f"{death} before this cell started, {deaths + 1} workers in a row (it is "
                                     "not handed out again)", 0.0, on_event)
            else:
                self.requeued[cell.key] = deaths + 1
                left.append(cell)
        return Task(tuple(left), task.imports, task.vectorized) if left else None

    def _fail(self, key: str, why: str, seconds: float, on_event: EventSink) -> None:
        done = Done(key, why, seconds)
        self.see(done)
        on_event(done)


# -- local processes --------------------------------------------------------------------------------


@dataclass(frozen=True)
class _TaskDone:
    """A worker's last word on a task: send the next one."""


def _worker_main(conn, parent_pid: int) -> None:
    # Ctrl-C goes to the whole process group; the grid process decides what happens to the workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    one_torch_thread()

    def alive() -> bool:
        return os.getppid() == parent_pid

    try:
        while True:
            if not conn.poll(1.0):
                if not alive():
                    return
                continue
            task = conn.recv()
            if task is None:
                return
            run_task(task, conn.send, alive)
            conn.send(_TaskDone())
    except (ParentGone, EOFError, BrokenPipeError):
        return


@dataclass
class _Slot:
    process: Any
    conn: Any
    task: Task | None = None


class _Pool:
    """The live worker processes of one ``LocalExecutor.run``, where their tasks come from, and the ledger.

    One worker per slot, started when there is a task for it; a worker whose source has no task now
    waits idle, and is told to stop once the source is exhausted. A slot leaves the pool when its
    worker stops or dies. A dead worker's unstarted cells go back to the source, to run first.
    """

    def __init__(self, ctx: Any, source: TaskSource, on_event: EventSink, workers: int) -> None:
        self.ctx, self.source, self.on_event, self.workers = ctx, source, on_event, workers
        self.slots: list[_Slot] = []
        self.ledger = _Ledger()

    @property
    def busy(self) -> bool:
        return any(slot.task is not None for slot in self.slots)

    def fill(self) -> None:
        """Give idle workers the source's tasks, start workers for the rest (up to ``workers``), and
        stop the idle ones once no task will come."""
        for slot in [s for s in self.slots if s.task is None]:
            if not self.assign(slot):
                break
        while len(self.slots) < self.workers and (task := self.source.next_task()) is not None:
            self.start_worker(task)
        if self.source.exhausted or not self.busy:
            for slot in [s for s in self.slots if s.task is None]:
                slot.conn.send(None)  # stop
                self.retire(slot)

    def start_worker(self, task: Task) -> None:
        """Spawn a worker and give it ``task``."""
        mine, theirs = self.ctx.Pipe(duplex=True)
        proc = self.ctx.Process(target=_worker_main, args=(theirs, os.getpid()),
                                name=f"ppmp-grid-worker-{len(self.slots)}", daemon=True)
        proc.start()
        theirs.close()
        slot = _Slot(proc, mine, task)
        self.slots.append(slot)
        mine.send(task)

    def assign(self, slot: _Slot) -> bool:
        """Send the slot's idle worker the source's next task; False when the source has none now."""
        slot.task = self.source.next_task()
        if slot.task is None:
            return False
        slot.conn.send(slot.task)
        return True

    def retire(self, slot: _Slot) -> None:
        self.slots.remove(slot)
        slot.conn.close()

    def died(self, slot: _Slot) -> None:
        """The slot's worker is gone: fail its running cell, requeue the rest, replace the worker."""
        slot.process.join(timeout=5)
        self.retire(slot)
        if slot.task is None:
            return
        code = slot.process.exitcode
        signame = f", killed by {signal.Signals(-code).name}" if code and code < 0 else ""
        death = f"worker process {slot.process.pid} died (exit code {code}{signame})"
        log.info("%s", death)
        rest = self.ledger.salvage(slot.task, death, self.on_event)
        if rest is not None:
            self.source.requeue(rest)

    def read(self, slot: _Slot) -> None:
        """Everything the worker has sent; its death if the pipe is closed or garbled."""
        while slot in self.slots and slot.conn.poll():
            try:
                event = slot.conn.recv()
            except Exception:  # EOF, or a message cut off by the worker's death
                self.died(slot)
                return
            if isinstance(event, _TaskDone):
                slot.task = None  # idle: the next fill() gives it a task, or stops it
            else:
                self.ledger.see(event)
                self.on_event(event)

    def serve(self, timeout: float) -> None:
        """Wait up to ``timeout`` for any worker to send or die, and handle what happened."""
        by_handle: dict[Any, _Slot] = {}
        for slot in self.slots:
            by_handle[slot.conn] = slot
            by_handle[slot.process.sentinel] = slot
        for ready in wait(list(by_handle), timeout=timeout):
            slot = by_handle[ready]
            if slot not in self.slots:
                continue
            self.read(slot)
            if slot in self.slots and not slot.process.is_alive():
                self.read(slot)  # what it sent before it died
                if slot in self.slots:
                    self.died(slot)

    def stop(self) -> None:
        """Terminate the workers still running (an interrupt or an error), then kill what lingers."""
        for slot in self.slots:
            if slot.process.is_alive():
                slot.process.terminate()
        for slot in self.slots:
            slot.process.join(timeout=5)
            if slot.process.is_alive():
                slot.process.kill()


class LocalExecutor(Executor):
    """A pool of spawned worker processes on this machine, each with its own pipe.

    Its own pool rather than ProcessPoolExecutor: when one worker dies the
    standard pool breaks and takes the other workers' cells with it; here only
    the dead worker's cell fails and a fresh worker takes its place. One pipe
    per worker (not a shared queue) so that a worker killed in the middle of a
    message garbles only its own channel.
    """

    kind = "local"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ExecutorError(f"-j must be at least 1, got {workers}")
        self.workers = workers

    def run(self, tasks: Sequence[Task] | TaskSource, on_event: EventSink, on_tick: Callable[[], None]) -> None:
        # spawn, not fork: the grid process holds a store connection and threads (same on every OS).
        pool = _Pool(mp.get_context("spawn"), as_source(tasks), on_event, self.workers)
        try:
            pool.fill()
            last_tick = 0.0
            while pool.slots:
                pool.serve(timeout=0.2)
                pool.fill()
                if time.monotonic() - last_tick >= 0.5:
                    on_tick()
                    last_tick = time.monotonic()
        finally:
            pool.stop()


# -- Ray ----------------------------------------------------------------------------------------------


def _import_ray():
    try:
        import ray  # optional: the ray extra, only for --executor ray
    except ImportError:
        raise ExecutorError("the ray executor needs Ray, which is not installed: pip install '.[ray]' "
                            "(or pip install 'ray[default]')") from None
    return ray


#: Where a local Ray (``--executor ray`` without ``--ray-address``) puts its node: this machine only.
LOOPBACK = "127.0.0.1"


@contextmanager
def _single_machine() -> Iterator[None]:
    """Ray's single-machine switch on while a local Ray starts.

    Asked for ``_node_ip_address="127.0.0.1"``, Ray on Linux takes the host's network address instead (a
    loopback node could not be joined from elsewhere), unless its switch for one-machine clusters is on: the
    variable ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, read once into ``ray._private.ray_constants`` when Ray
    is imported (as in Ray 2.61). With it the node's servers (GCS, raylet, object manager, workers) listen
    on loopback. A cluster (``--ray-address``) never passes through here: its addresses are the user's.
    """
    # optional: the ray extra (_import_ray above); private, as the switch has no public setter
    from ray._private import ray_constants

    before = getattr(ray_constants, "ENABLE_RAY_CLUSTER", None)
    if before is None:  # a Ray without the switch: its own choice of address
        yield
        return
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before


def _ray_task(task: Task, events) -> None:
    one_torch_thread()
    # ray.util.queue.Queue.put waits for the queue actor, so a task's events are all there when it returns.
    run_task(task, events.put)


class RayExecutor(Executor):
    """Each task is a Ray task (one CPU) on an existing cluster, or on a local Ray started for this grid."""

    kind = "ray"

    def __init__(self, workers: int | None, address: str | None = None) -> None:
        self.ray = _import_ray()
        if workers is not None and workers < 1:
            raise ExecutorError(f"-j must be at least 1, got {workers}")
        self.address = address
        self._owns_ray = False
        self.workers = workers or (0 if address else default_workers())
        if address and not workers:
            # The grid's header and parent run name the cluster's CPUs, so connect now to count them.
            self._connect()
            self.workers = self.cluster_cpus()

    def cluster_cpus(self) -> int:
        """The CPUs of the connected cluster (at least 1)."""
        return max(1, int(self.ray.cluster_resources().get("CPU", 1)))

    def _connect(self) -> None:
        """Connect to the cluster (or start a local Ray) unless connected; remember whether we started it."""
        ray = self.ray
        if ray.is_initialized():
            return
        quiet = dict(include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING,
                     configure_logging=True)
        try:
            if self.address:
                ray.init(address=self.address, runtime_env=cluster_runtime_env(), **quiet)
            else:
                # Local workers import the harness from wherever this process does.
                runtime_env = {"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p),
                                            "OMP_NUM_THREADS": "1"}}
                with _single_machine():
                    ray.init(num_cpus=self.workers, runtime_env=runtime_env, _node_ip_address=LOOPBACK, **quiet)
        except Exception as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            where = f"the Ray cluster at {self.address}" if self.address else "a local Ray"
            raise ExecutorError(f"cannot start {where}: {first}") from None
        self._owns_ray = True

    def run(self, tasks: Sequence[Task] | TaskSource, on_event: EventSink, on_tick: Callable[[], None]) -> None:
        ray = self.ray
        source = as_source(tasks)
        self._connect()
        inflight: dict[Any, Task] = {}
        events = None
        try:
            from ray.util.queue import Queue  # optional: Ray (_import_ray says how to install it)
            from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

            if not self.workers:
                self.workers = self.cluster_cpus()
            # The events queue lives on the driver's node: a worker node that dies must not take every
            # cell's events with it.
            here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)
            events = Queue(actor_options={"num_cpus": 0, "scheduling_strategy": here})
            remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
            ledger = _Ledger()
            last_tick = 0.0
            while True:
                while len(inflight) < self.workers and (task := source.next_task()) is not None:
                    inflight[remote.remote(task, events)] = task
                if not inflight:
                    break  # the source is exhausted, or has nothing to give with nothing running
                _drain(events, ledger, on_event, 0.2)
                ready, _ = ray.wait(list(inflight), num_returns=len(inflight), timeout=0)
                if ready:
                    _drain(events, ledger, on_event, 0)
                for ref in ready:
                    rest = self._collect(ref, inflight.pop(ref), ledger, on_event)
                    if rest is not None:
                        source.requeue(rest)
                if time.monotonic() - last_tick >= 0.5:
                    on_tick()
                    last_tick = time.monotonic()
        finally:
            for ref in inflight:
                ray.cancel(ref, force=True)
            if events is not None:
                events.shutdown()
            if self._owns_ray:
                ray.shutdown()
                self._owns_ray = False

    def _collect(self, ref: Any, task: Task, ledger: _Ledger, on_event: EventSink) -> Task | None:
        """A finished Ray task; if its worker died, its cells' failure and the cells still to run."""
        try:
            self.ray.get(ref)
        except Exception as exc:  # the worker died (a cell's own exception is an event)
            death = f"Ray worker failed ({str(exc).splitlines()[0]})"
            return ledger.salvage(task, death, on_event)
        return None


def _drain(events: Any, ledger: _Ledger, on_event: EventSink, timeout: float) -> None:
    """Hand the cells' events from Ray's queue to ``on_event`` (waiting up to ``timeout`` for the first)."""
    from ray.util.queue import Empty  # optional: Ray (_import_ray says how to install it)

    try:
        batch = [events.get(timeout=timeout)] if timeout else []
    except Empty:
        batch = []
    size = events.size()
    if size:
        batch += events.get_nowait_batch(size)
    for event in batch:
        ledger.see(event)
        on_event(event)


#: The packages a cell runs; shipped to a cluster's nodes with every grid (see ``cluster_runtime_env``).
PACKAGES = ("agents", "harness", "studies", "reports")


def cluster_runtime_env() -> dict[str, Any]:
    """Ray's runtime_env for a grid on a cluster: this checkout's packages as ``py_modules``.

    Ray uploads them once per grid and puts them first on every worker's path, so the
    nodes run the driver's code (the commit its runs are tagged with) and need only the
    dependencies installed, not this package. ``PPMP_RAY_PY_MODULES=0`` turns it off
    (nodes with the package installed at the same commit).
    """
    env: dict[str, Any] = {"env_vars": {"OMP_NUM_THREADS": "1"}}
    if os.environ.get("PPMP_RAY_PY_MODULES", "1") != "0":
        root = Path(__file__).resolve().parents[2]
        env["py_modules"] = [str(root / name) for name in PACKAGES if (root / name).is_dir()]
    return env


def make_executor(kind: str, workers: int | None, ray_address: str | None = None) -> Executor:
    if kind == "local":
        return LocalExecutor(workers or default_workers())
    if kind == "ray":
        return RayExecutor(workers, ray_address)
    raise ExecutorError(f"unknown executor {kind!r}; expected local or ray")


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS
        return os.cpu_count() or 1

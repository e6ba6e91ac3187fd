"""A worker: claim a job, train it, write its results, repeat. The unit `ablate run` and clusters start.

Process set-up happens before JAX is imported (`configure_process`): the worker is pinned to its core, the
persistent compilation cache lives under $ABLATE_HOME, and GPU memory is not preallocated, so several
workers can share one device. A heartbeat thread extends the job's lease while it trains; if the lease is
lost (the job was cancelled or pruned, or it expired and went to another worker) the worker abandons that
job at the next chunk boundary without touching it, and takes the next one.

A job whose dataset is made here and missing makes it first (ablate.ondemand): once across workers (on every
machine using the database: the factory's lock is the database's), the others take other jobs meanwhile,
or wait for it when nothing else is left.

A job that fails records one line in `error`: the message of a mistake the user can fix (a D4RL file moved
after planning, an unreadable file, shapes that do not match), or for an internal error its type and
message, with the traceback in this worker's log. Failed jobs are not retried (`ablate retry` does that).

Signals: SIGINT, SIGTERM, SIGUSR1 and SIGUSR2 finish the current chunk, checkpoint it, give the job back
(pending, the attempt not counted) and exit; while a dataset is being made they stop the making (what is
written stays) and give the job back. A second SIGINT (Ctrl-C twice) exits at once (the lease then expires,
or `ablate run` requeues the job as soon as it sees the process gone); more SIGTERM/SIGUSR1/SIGUSR2 change
nothing, because Slurm sends its signals to every process of a task (the worker gets each one both from
Slurm and from the process that started it) and follows a time-limit warning with SIGTERM.

Lingering (`--linger`, what cluster workers do): with nothing pending, a worker stays while jobs it may take
are still running elsewhere, requeueing expired leases, so the job of a worker killed without warning
(SIGKILL, a lost node) resumes on it. One worker per selection lingers at a time (a database lock); the
others exit.

A full disk, whichever layer reports it (ablate.disk), gives the job back and stops the worker. A checkpoint
that cannot be written for another reason fails the attempt (retried up to max_attempts); one that cannot be
read back is set aside and the job resumes from an older one or from scratch (ablate.checkpoints).

When started by `ablate run` (--parent), a watch thread notices the pool's death within a second, gives the
job back and exits, wherever the worker is.

Packs (`--pack K|auto`, ablate.pack): K jobs claimed together and trained as one program, each settled on
its own with every guarantee above; `auto` is 1 on a CPU, where this loop runs unchanged.

Exit codes: 0 nothing left to do (or --max-jobs reached), 75 recycled itself after --recycle-after jobs
(start a fresh one), 74 the disk is full, 129 its pool is gone, 130 interrupted.
"""

from __future__ import annotations

import functools
import hashlib
import os
import signal
import socket
import threading
import time
import traceback
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

from ablate import __version__, runtime, settings
from ablate.errors import is_user_error, one_line
from ablate.exits import EXIT_DISK_FULL, EXIT_IDLE, EXIT_INTERRUPTED, EXIT_ORPHANED, EXIT_RECYCLE

# Stop gracefully, however many arrive: Slurm's preemption/cancel (TERM) and time-limit warnings (--signal)
GRACEFUL_SIGNALS = (signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2)


def configure_process(cpu: int | None) -> None:
    """Pin to `cpu` and set the JAX/XLA environment. Call before anything imports jax."""
    if cpu is not None:
        os.sched_setaffinity(0, {int(cpu)})
    cache = settings.home() / "jax-cache"
    cache.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(cache))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    settings.headless_mujoco()


def heartbeat_period(lease_seconds: float) -> float:
    """Seconds between heartbeats: six per lease, between 1 and 10 s."""
    return max(1.0, min(10.0, lease_seconds / 6))


def default_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


@dataclass
class WorkerOptions:
    lease_seconds: float = 120.0
    heartbeat_seconds: float = 10.0
    poll_seconds: float = 2.0
    wait: bool = False  # keep polling when nothing is pending (a cluster worker); else exit
    max_jobs: int | None = None  # stop after this many jobs
    recycle_after: int | None = 50  # exit with EXIT_RECYCLE after this many jobs (jit caches stay bounded)
    parent_pid: int | None = None  # stop gracefully when this process (ablate run) is gone
    linger: bool = False  # with nothing pending, stay while matching jobs run elsewhere (one lingerer at a time)
    pack: int | str = 1  # jobs trained as one program (ablate.pack); 'auto': 1 on a CPU, probed on a GPU


class _Heartbeat(threading.Thread):
    """Extends the lease every few seconds with the latest progress; sets `lost` when the lease is gone
    (cancelled, pruned, or expired and requeued): that job stops at its next chunk, the worker goes on."""

    def __init__(self, store, job_id: int, worker: str, options: WorkerOptions):
        super().__init__(daemon=True, name=f"heartbeat-{job_id}")
        self.store, self.job_id, self.worker, self.options = store, job_id, worker, options
        self.lost = threading.Event()
        self.done = threading.Event()
        self.step, self.rate = 0, None

    def progress(self, step: int, rate: float) -> None:
        self.step, self.rate = step, (rate or None)

    def run(self) -> None:
        while not self.done.wait(self.options.heartbeat_seconds):
            try:
                alive = self.store.heartbeat(self.job_id, self.worker, self.options.lease_seconds,
                                             self.step, self.rate)
            except Exception:  # a database hiccup: try again next beat; the lease has slack
                continue
            if not alive:
                self.lost.set()
                return


class _EitherSet:
    """Set when any of its events is: a job stops when the worker is asked to, or when it lost its lease."""

    def __init__(self, *events: threading.Event):
        self.events = events

    def is_set(self) -> bool:
        return any(event.is_set() for event in self.events)


class _ParentWatch(threading.Thread):
    """Notices within a second that the process that started this worker (`ablate run`) is gone, wherever the
    worker is (training, evaluating, between jobs): gives the worker's job back and exits at once, so an
    orphan never goes on claiming jobs beside a new pool. The job resumes from its last checkpoint."""

    def __init__(self, parent: int, give_back: Callable[[], object], interval: float = 1.0):
        super().__init__(daemon=True, name="parent-watch")
        self.parent, self.give_back, self.interval = parent, give_back, interval

    def run(self) -> None:
        while os.getppid() == self.parent:
            time.sleep(self.interval)
        try:
            self.give_back()
        finally:
            print("the pool that started this worker is gone: job given back, exiting", flush=True)
            os._exit(EXIT_ORPHANED)


class _SignalStop(threading.Thread):
    """Sets `event` for the signal handlers, which must take no lock: Event.set takes one, so a handler that
    ran while the main thread was inside that event's wait or set, or a second signal arriving while the
    first handler sets it (Slurm sends several at once), would wait for itself forever. A handler writes a
    byte to a pipe instead; this thread reads it and sets the event."""

    def __init__(self, event: threading.Event):
        super().__init__(daemon=True, name="signal-stop")
        self.event = event
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)
        self.start()

    def request(self) -> None:
        try:
            os.write(self._write, b"s")
        except BlockingIOError:  # the pipe is full of requests already
            pass

    def run(self) -> None:
        while os.read(self._read, 1):
            self.event.set()


class Worker:
    def __init__(self, store, name: str, checkpoint_root: Path, filter=None, options: WorkerOptions | None = None):
        self.store, self.name, self.filter = store, name, filter
        self.checkpoint_root = Path(checkpoint_root)
        self.options = options or WorkerOptions()
        self.stop = threading.Event()
        self.jobs_run = 0
        self._interrupts = 0
        self._stopped_by_signal = False
        self._linger_lock, self._lingering = ExitStack(), False
        self.trainer = None
        self.device: str | None = None  # where this worker trains, stored with each job it claims

    def _on_interrupt(self, _signum, _frame) -> None:
        self._interrupts += 1
        if self._interrupts > 1:
            os._exit(EXIT_INTERRUPTED)
        self._signal_stop.request()

    def _on_stop(self, _signum, _frame) -> None:
        self._stopped_by_signal = True
        self._signal_stop.request()

    def install_signal_handlers(self) -> None:
        self._signal_stop = _SignalStop(self.stop)
        signal.signal(signal.SIGINT, self._on_interrupt)
        for graceful in GRACEFUL_SIGNALS:
            signal.signal(graceful, self._on_stop)

    def _lingers(self) -> bool:
        """Whether to stay although nothing is pending: matching jobs still run elsewhere and this worker
        holds (or now takes) the selection's linger lock."""
        if not self.options.linger or self.store.running_count(self.filter) == 0:
            return False
        if not self._lingering:
            if not self._linger_lock.enter_context(self.store.lock(f"linger:{self.filter!r}", wait=False)):
                self._linger_lock.close()
                return False
            self._lingering = True
            print(f"{self.name}: nothing pending; staying while jobs run elsewhere", flush=True)
        return True

    def _stop_lingering(self) -> None:
        self._linger_lock.close()
        self._lingering = False

    def _claim(self, busy: set[str]):
        """(job, waiting): the oldest pending job whose dataset no other process is making; else, when only
        such jobs are left, one of them (waiting: it waits for its dataset)."""
        from ablate import ondemand

        busy -= {name for name in busy if ondemand.missing({"dataset": name}) is None}
        claim = functools.partial(self.store.claim, self.name, self.options.lease_seconds, self.filter,
                                  code_version=__version__, device=self.device)
        job = claim(skip_datasets=sorted(busy))
        if job is None and busy:
            return claim(), True
        return job, False

    def _dataset_ready(self, job, wait: bool) -> bool:
        """Make the job's dataset if it is made here and missing. False: another process is making it (and
        `wait` is False). Raises ondemand.Stopped when the worker is asked to stop meanwhile."""
        from ablate import ondemand

        name = ondemand.missing(job.config)
        if name is None:
            return True

        def say(line: str) -> None:
            print(f"{self.name}: job {job.id}: {line}", flush=True)

        report = ondemand.Reporter(name, lambda text: self.store.set_activity(job.id, self.name, text), say,
                                   self.stop)
        if not wait:
            if not ondemand.make_for(job.config, wait=False, report=report, log=say,
                                     database_lock=self.store.lock):
                say(f"dataset {name} is being made by another process: taking another job meanwhile")
                return False
        else:
            waiting = f"waiting for dataset {name}, which another process is making"
            self.store.set_activity(job.id, self.name, waiting)
            say(waiting)
            while not ondemand.make_for(job.config, wait=False, report=report, log=say,
                                        database_lock=self.store.lock):
                if self.stop.wait(self.options.poll_seconds):
                    raise ondemand.Stopped(f"stopped while waiting for dataset {name}")
        say(f"dataset {name} is ready")
        self.store.set_activity(job.id, self.name, None, restart_clock=True)
        return True

    def _failure(self, job, error: Exception) -> str:
        """The one line a failed job records; an internal error's traceback goes to this worker's log."""
        if is_user_error(error):
            message = one_line(str(error))
            print(f"{self.name}: job {job.id} failed: {message}", flush=True)
            return message
        print(f"{self.name}: job {job.id} failed with an internal error:\n{traceback.format_exc()}", flush=True)
        first = one_line(str(error).strip().splitlines()[0] if str(error).strip() else "")
        return (f"internal error: {type(error).__name__}{': ' + first if first else ''} "
                f"(the traceback is in the log of worker {self.name})")

    def _give_back(self, job, why: str) -> None:
        try:
            self.store.release(job.id, self.name)
        except Exception as error:  # the database itself may be on the full disk: the lease then expires
            why += f" (could not give it back: {one_line(str(error))[:200]}; its lease will expire)"
        print(f"{self.name}: job {job.id} given back: {why}", flush=True)

    def serve(self) -> int:
        try:
            return self._serve()
        finally:
            self._stop_lingering()

    def _serve(self) -> int:
        from ablate.checkpoints import CheckpointDir
        from ablate.disk import is_disk_full
        from ablate.ondemand import Stopped
        from ablate.trainer import CheckpointWriteError, Trainer

        if self.options.parent_pid is not None:
            _ParentWatch(self.options.parent_pid, lambda: self.store.release_worker(self.name)).start()
        trainer = self.trainer = Trainer(log=lambda line: print(f"{self.name}: {line}", flush=True))
        if self.options.pack != 1:
            from ablate.pack.serve import PackServer, resolve_size

            size = resolve_size(self.options.pack, trainer.log)
            if size != 1:
                return PackServer(self, size).serve()
        busy: set[str] = set()  # datasets another process is making: their jobs wait until nothing else is left
        while not self.stop.is_set():
            if self.options.max_jobs is not None and self.jobs_run >= self.options.max_jobs:
                return EXIT_IDLE
            if self.options.recycle_after and self.jobs_run >= self.options.recycle_after:
                return EXIT_RECYCLE
            self.store.requeue_expired()
            job, waiting = self._claim(busy)
            if job is None:
                if not (self.options.wait or self._lingers()):
                    return EXIT_IDLE
                self.stop.wait(self.options.poll_seconds)
                continue
            self._stop_lingering()  # busy again: another idle worker may linger
            beat = _Heartbeat(self.store, job.id, self.name, self.options)
            beat.start()
            try:
                if not self._dataset_ready(job, waiting):
                    self.store.release(job.id, self.name)
                    busy.add(job.dataset)
                    continue
                folder = self.checkpoint_root / f"{job.id}-{job.config_hash[:16]}"
                result = trainer.run(job, self.store, self.name, CheckpointDir(folder),
                                     _EitherSet(self.stop, beat.lost), beat.progress)
            except Stopped as stopped:
                self._give_back(job, str(stopped))
                continue
            except Exception as error:
                if is_disk_full(error):  # every next job would fail the same way: stop this worker
                    self._give_back(job, f"the disk is full ({one_line(str(error))[:300]})")
                    return EXIT_DISK_FULL
                # A checkpoint that could not be written is the machine's trouble, not the job's: another
                # attempt (counted) may succeed. Anything else means its configuration or data is broken (a
                # dying process never gets here): no retry.
                retry = isinstance(error, CheckpointWriteError)
                self.store.fail(job.id, self.name, self._failure(job, error), retry=retry)
                self.jobs_run += 0 if retry else 1
                continue
            finally:
                beat.done.set()
                beat.join()
            self.jobs_run += 1
            started = trainer.timings[-1]["start_step"] if trainer.timings else 0
            print(f"{self.name}: job {job.id} {'lost' if beat.lost.is_set() else result.outcome} at step "
                  f"{result.step} (started at step {started})", flush=True)
            if beat.lost.is_set():
                continue
            if result.outcome == "done":
                self.store.finish(job.id, self.name)
            elif result.outcome == "diverged":
                self.store.mark_diverged(job.id, self.name, result.step, result.error)
            elif result.outcome == "stopped":
                self.store.release(job.id, self.name)
                self.jobs_run -= 1
        return EXIT_INTERRUPTED if self._interrupts or self._stopped_by_signal else EXIT_IDLE


def checkpoint_root(db_url: str) -> Path:
    """$ABLATE_HOME/checkpoints/<database key>: jobs of different databases never share a folder (the key
    hashes the database's identity, not the URL's text: see db.engine.identity)."""
    from db.engine import identity

    key = hashlib.sha1(identity(db_url).encode()).hexdigest()[:10]
    return settings.home() / "checkpoints" / key


def serve(db_url: str, name: str | None = None, cpu: int | None = None, filter=None,
          options: WorkerOptions | None = None) -> int:
    """Set up this process, then run a worker until nothing is left; returns the exit code."""
    configure_process(cpu)
    import jax

    # Evaluation calls a small policy between env steps: asynchronous dispatch only adds latency there.
    jax.config.update("jax_cpu_enable_async_dispatch", False)
    from ablate.devices import device_note, jax_device
    from db import open_store

    store = open_store(db_url)
    worker = Worker(store, name or default_name(), checkpoint_root(db_url), filter, options)
    worker.device = jax_device()
    print(f"{worker.name}: pid {os.getpid()}, cpu {'any' if cpu is None else cpu}, device {worker.device}"
          f"{device_note(worker.device)}, memory allocator {runtime.loaded()}, pack {worker.options.pack}", flush=True)
    worker.install_signal_handlers()
    try:
        return worker.serve()
    finally:
        store.close()

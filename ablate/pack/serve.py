"""The worker's loop for packs: claim K jobs at once, train them as one program, settle each on its own.

It keeps every guarantee of the single-job loop (ablate.worker), per member: one claim leases the pack in
one transaction (`Store.claim_pack`), a heartbeat thread extends every member's lease, and each member's
end is written under its own job as it happens (done, diverged, failed with its one line). A member whose
lease is lost (cancelled, pruned, expired) leaves the pack untouched while the others go on. Ctrl-C and
Slurm's signals stop the pack at its next chunk boundary and give every member back (pending, the attempt
not counted); a full disk gives them back and stops the worker; the parent watch, lingering, --max-jobs
(counted in jobs) and --recycle-after work as they do for single jobs. A member whose dataset another
process is making is given back and its dataset skipped meanwhile, as a single job's would be.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from ablate import __version__
from ablate.exits import EXIT_DISK_FULL, EXIT_IDLE, EXIT_INTERRUPTED, EXIT_RECYCLE
from ablate.pack.key import pack_key


class PackHeartbeat(threading.Thread):
    """Extends the leases of a pack's members every few seconds, each with its latest progress. A member whose
    heartbeat is refused has lost its lease: `lost(job_id)` says so from then on, and it is beaten no more."""

    def __init__(self, store, job_ids: list[int], worker: str, lease_seconds: float, period: float):
        super().__init__(daemon=True, name=f"heartbeat-pack-{job_ids[0]}")
        self.store, self.worker, self.lease_seconds, self.period = store, worker, lease_seconds, period
        self.done = threading.Event()
        self._lock = threading.Lock()
        self._beating = set(job_ids)
        self._lost: set[int] = set()
        self._progress: dict[int, tuple[int, float | None]] = {job_id: (0, None) for job_id in job_ids}

    def progress(self, job_id: int, step: int, rate: float) -> None:
        self._progress[job_id] = (step, rate or None)

    def lost(self, job_id: int) -> bool:
        return job_id in self._lost

    def leave(self, job_id: int) -> None:
        """The member ended here: no more heartbeats for it."""
        with self._lock:
            self._beating.discard(job_id)

    def run(self) -> None:
        while not self.done.wait(self.period):
            with self._lock:
                beating = sorted(self._beating)
            for job_id in beating:
                step, rate = self._progress[job_id]
                try:
                    alive = self.store.heartbeat(job_id, self.worker, self.lease_seconds, step, rate)
                except Exception:  # a database hiccup: try again next beat; the lease has slack
                    continue
                if not alive:
                    with self._lock:
                        if job_id in self._beating:  # not ended here meanwhile
                            self._lost.add(job_id)
                            self._beating.discard(job_id)


class PackServer:
    """Serves packs of up to `size` jobs (an int > 1, or 'auto' on an accelerator) for `worker`, an
    ablate.worker.Worker whose store, options, stop event and per-job steps it shares."""

    def __init__(self, worker, size: int | str):
        from ablate.pack.trainer import PackTrainer

        self.worker, self.size = worker, size
        self.store, self.name, self.options = worker.store, worker.name, worker.options
        self.packer = PackTrainer(worker.trainer, log=self._say)
        self.busy: set[str] = set()  # datasets another process is making, as in Worker._claim

    def _say(self, line: str) -> None:
        print(f"{self.name}: {line}", flush=True)

    def serve(self) -> int:
        worker, options = self.worker, self.options
        while not worker.stop.is_set():
            if options.max_jobs is not None and worker.jobs_run >= options.max_jobs:
                return EXIT_IDLE
            if options.recycle_after and worker.jobs_run >= options.recycle_after:
                return EXIT_RECYCLE
            self.store.requeue_expired()
            size = self._size()
            if worker.stop.is_set():  # while the probe's job waited for its dataset
                break
            jobs, waiting = self._claim(size)
            if not jobs:
                if not (options.wait or worker._lingers()):
                    return EXIT_IDLE
                worker.stop.wait(options.poll_seconds)
                continue
            worker._stop_lingering()  # busy again: another idle worker may linger
            code = self._run(jobs, waiting)
            if code is not None:
                return code
        return EXIT_INTERRUPTED if worker._interrupts or worker._stopped_by_signal else EXIT_IDLE

    def _size(self) -> int:
        size = self.size if isinstance(self.size, int) else self._probed_size()
        if self.options.max_jobs is not None:
            size = min(size, self.options.max_jobs - self.worker.jobs_run)
        return max(1, size)

    def _probed_size(self) -> int:
        """--pack auto on an accelerator: the probed size for the next pending job's program (claimed
        alone to find its program, measured once per program shape, then given back)."""
        from ablate.ondemand import Stopped
        from ablate.pack.probe import size_for

        jobs, waiting = self._claim(1)
        if not jobs:
            return 1
        [lead] = jobs
        beat = PackHeartbeat(self.store, [lead.id], self.name, self.options.lease_seconds,
                             self.options.heartbeat_seconds)
        beat.start()
        try:
            if not self.worker._dataset_ready(lead, waiting):
                self.busy.add(lead.dataset)
                return 1
            return size_for(self.packer, lead, log=self._say)
        except Stopped:
            return 1
        finally:
            beat.done.set()
            beat.join()
            self.store.release(lead.id, self.name)

    def _claim(self, size: int):
        """(jobs, waiting) as Worker._claim, for a pack of up to `size` jobs; ([], False) for none."""
        from ablate import ondemand

        self.busy -= {name for name in self.busy if ondemand.missing({"dataset": name}) is None}

        def claim(skip=()):
            return self.store.claim_pack(self.name, self.options.lease_seconds, size, pack_key, self.worker.filter,
                                         code_version=__version__, skip_datasets=sorted(skip),
                                         device=self.worker.device)

        jobs = claim(self.busy)
        if not jobs and self.busy:
            jobs = claim()
            return (jobs, True) if jobs else ([], False)
        return jobs, False

    def _run(self, jobs: list, waiting: bool) -> int | None:
        """Train one pack; an exit code when the worker must stop, else None."""
        from ablate.checkpoints import CheckpointDir
        from ablate.disk import is_disk_full
        from ablate.ondemand import Stopped
        from ablate.trainer import CheckpointWriteError

        worker = self.worker
        held = {job.id: job for job in jobs}  # members this worker still holds and must settle
        beat = PackHeartbeat(self.store, list(held), self.name, self.options.lease_seconds,
                             self.options.heartbeat_seconds)
        beat.start()
        size = len(jobs)

        def ended(job, outcome) -> None:
            beat.leave(job.id)
            held.pop(job.id, None)
            if beat.lost(job.id):
                self._say(f"job {job.id} lost (its lease is gone)")
                return
            if isinstance(outcome, Exception):
                retry = isinstance(outcome, CheckpointWriteError)
                self.store.fail(job.id, self.name, worker._failure(job, outcome), retry=retry)
                worker.jobs_run += 0 if retry else 1
                return
            self._report(job, outcome.outcome, outcome.step, size)
            if outcome.outcome == "done":
                self.store.finish(job.id, self.name)
            else:
                self.store.mark_diverged(job.id, self.name, outcome.step, outcome.error)
            worker.jobs_run += 1

        try:
            ready = self._datasets_ready(jobs, waiting, held)
            folders = [CheckpointDir(worker.checkpoint_root / f"{job.id}-{job.config_hash[:16]}") for job in ready]
            results = self.packer.run(ready, self.store, folders, worker.stop, beat.lost, beat.progress,
                                      ended) if ready else {}
        except Stopped as stopped:
            self._give_back(held, str(stopped))
            return None
        except Exception as error:
            if is_disk_full(error):
                self._give_back(held, f"the disk is full ({str(error).splitlines()[0][:300]})")
                return EXIT_DISK_FULL
            for job in list(held.values()):  # the shared program failed: every member still held fails
                self.store.fail(job.id, self.name, worker._failure(job, error), retry=False)
                worker.jobs_run += 1
            return None
        finally:
            beat.done.set()
            beat.join()
        for job_id, result in results.items():
            job = held.pop(job_id)
            if beat.lost(job_id):
                continue
            self._report(job, result.outcome, result.step, size)
            self.store.release(job_id, self.name)
        for job in held.values():  # left the pack when their leases were lost
            self._say(f"job {job.id} lost (its lease is gone)")
        return None

    def _datasets_ready(self, jobs: list, waiting: bool, held: dict) -> list:
        """The members whose datasets are ready (made here first when missing); the others are given back
        and their datasets skipped until made. Raises ondemand.Stopped when asked to stop meanwhile."""
        ready, checked = [], {}
        for job in jobs:
            if job.dataset not in checked:
                checked[job.dataset] = self.worker._dataset_ready(job, waiting)
            if checked[job.dataset]:
                ready.append(job)
            else:
                self.store.release(job.id, self.name)
                held.pop(job.id)
                self.busy.add(job.dataset)
        return ready

    def _give_back(self, held: dict, why: str) -> None:
        for job in list(held.values()):
            self.worker._give_back(job, why)
        held.clear()

    def _report(self, job, outcome: str, step: int, size: int) -> None:
        started = next((t["start_steps"][t["jobs"].index(job.id)] for t in reversed(self.packer.timings)
                        if job.id in t["jobs"]), 0)
        self._say(f"job {job.id} {outcome} at step {step} (started at step {started}; in a pack of {size})")


def resolve_size(size: int | str, log: Callable[[str], None]) -> int | str:
    """--pack as the worker serves it: 'auto' is 1 on a CPU (packing does not pay there, as measured) and
    stays 'auto' (probed per program shape) on an accelerator."""
    from ablate.devices import accelerated

    if size == "auto" and not accelerated():
        log("pack size 1 (--pack auto on a CPU: packed jobs train slower there than one alone)")
        return 1
    return size

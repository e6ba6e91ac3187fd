"""`ablate tune`: ask Optuna for trials, plan each as jobs, let the worker pool train them, report every
evaluation back to its trial, prune, and tell Optuna how each trial ended.

The tuner is a loop over the store (`Tuner.tick`, about once a second) while the pool trains: it reads the
eval rows of the running trials' jobs, reports each step that all of a trial's jobs have reached (the
trial's mean score there, ablate.tune.trials), asks the pruner, and asks for new trials while fewer jobs
are pending than there are workers, until `trials` trials count (below). Ending states:
- complete: every job done; the value is the score at the last step.
- pruned: the pruner said so at a step; the trial's pending and running jobs become `pruned` (their eval
  rows stay; a running job's worker stops at its next heartbeat), except jobs another sweep or another
  running trial also has. A trial whose job was pruned that way by another trial is pruned too.
- diverged (told as pruned, so the sampler learns that the region is bad): a job diverged; the trial is
  pruned at the step its diverged job reached, with the trial's last reported value there (no value when
  it diverged before its first evaluation), and its other jobs are pruned. TPE ranks a pruned trial below
  every complete one, the further it got the better; a failed trial it would ignore.
- failed: a job failed or was cancelled, its dataset has no score of the file's kind, or the trial's
  values break a rule of the algorithm; its other jobs are pruned at once.

`trials` counts the trials that are running, complete or pruned (diverged ones included): a failed trial
tells nothing about its values, so another is asked in its place, until as many trials have failed as
`trials`, 3 at least (then the tuner stops asking, and exits 1). `timeout` (seconds of this run) stops the asking
too; the running trials end as usual.

Nothing is lost or repeated when the tuner is killed, whatever the moment: a trial is in Optuna's storage
(running, with its parameters) before its jobs are planned, and one found without jobs is planned then;
intermediate values are derived again from the eval rows and a step already reported is skipped; a
pruned trial's jobs are marked before the trial is told, and a running trial with a pruned job is told
pruned. So the next run picks up every running trial and the jobs in the queue (a dead tuner's workers
give their jobs back at their next heartbeat), and asks only for the trials still missing.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import optuna
from optuna.trial import TrialState

from ablate.plan.summary import value_text
from ablate.pool import Pool, PoolOptions
from ablate.progress import PlainDisplay
from ablate.tune import trials as trial_jobs
from ablate.tune.algorithms import make_sampler
from ablate.tune.spec import Tune
from agents.choices import ChoiceError
from db import JobFilter, Store

BROKEN = ("failed", "cancelled")
FAILURE_ATTR = "ablate.failure"
PRUNED_ATTR = "ablate.pruned_at"
DIVERGED_ATTR = "ablate.diverged"
MIN_FAILURES = 3  # failed trials that stop the asking, when the study asks for fewer trials


class Tuner:
    def __init__(self, tune: Tune, study: optuna.Study, store: Store, trials: int, workers: int,
                 out: Callable[[str], None] = print, clock: Callable[[], float] = time.monotonic):
        self.tune, self.study, self.store, self.target, self.out = tune, study, store, trials, out
        self.capacity = max(1, workers)  # pending jobs to keep queued: one per worker
        self.clock = clock
        self.deadline = clock() + tune.timeout_s if tune.timeout_s is not None else None
        self._live: dict[int, optuna.trial.Trial] = {}
        self._resumed_checked: set[int] = set()

    # ------------------------------------------------------------------ state
    def _trials(self) -> list[optuna.trial.FrozenTrial]:
        return self.study.get_trials(deepcopy=False)

    def started(self) -> list[optuna.trial.FrozenTrial]:
        return [t for t in self._trials() if t.state != TrialState.WAITING]

    def counted(self) -> int:
        """The trials that count towards `trials`: running, complete or pruned (not failed)."""
        return sum(1 for t in self.started() if t.state != TrialState.FAIL)

    def failures(self) -> int:
        return sum(1 for t in self.started() if t.state == TrialState.FAIL)

    def gave_up(self) -> bool:
        """As many trials failed as the study asks for (3 at least): something is wrong beyond one trial."""
        return self.failures() >= max(MIN_FAILURES, self.target)

    def timed_out(self) -> bool:
        return self.deadline is not None and self.clock() >= self.deadline

    def asking(self) -> bool:
        return self.counted() < self.target and not self.gave_up() and not self.timed_out()

    def finished(self) -> bool:
        return not self.asking() and not any(t.state == TrialState.RUNNING for t in self.started())

    def pending_jobs(self) -> int:
        jobs = trial_jobs.study_jobs(self.store.engine, self.tune.name)
        return len({job.id for listed in jobs.values() for job in listed if job.status == "pending"})

    # ------------------------------------------------------------------ one pass
    def tick(self) -> bool:
        """Advance every running trial, ask for more while there is room; True when the study is done."""
        listed = trial_jobs.study_jobs(self.store.engine, self.tune.name)
        running = [t for t in self._trials() if t.state == TrialState.RUNNING]
        ids = [job.id for t in running for job in listed.get(t.number, [])]
        frame = trial_jobs.eval_frame(self.store.engine, ids, trial_jobs.score_column(self.tune))
        # Statuses are read after the rows: a job seen done then has all its rows in `frame` or the next
        # tick's, and every row in `frame` was written after the jobs it saw finish (a lone worker's earlier
        # trial is complete before its next trial's first step is judged against it).
        jobs = trial_jobs.study_jobs(self.store.engine, self.tune.name)
        for frozen in running:
            self._advance(frozen, jobs.get(frozen.number, []), frame, {t.number for t in running})
        self._ask_more()
        return self.finished()

    def _trial(self, frozen: optuna.trial.FrozenTrial) -> optuna.trial.Trial:
        if frozen.number not in self._live:
            self.study.sampler = make_sampler(self.tune.sampler, frozen.number, self.tune.space)
            self._live[frozen.number] = optuna.trial.Trial(self.study, frozen._trial_id)
        return self._live[frozen.number]

    def _advance(self, frozen, jobs, frame, running: set[int]) -> None:
        trial = self._trial(frozen)
        if not jobs:  # asked, but its jobs were never planned (the tuner died in between)
            self._prepare(trial)
            return
        ids = [job.id for job in jobs]
        broken = [job for job in jobs if job.status in (*BROKEN, "diverged")]
        if broken:
            job = broken[0]
            why = (job.error or "").strip().splitlines()[-1:] or [""]
            what = f"job {job.id} ({job.dataset}, seed {job.seed}) {job.status}" + (f": {why[0][:200]}" if why[0] else "")
            self._stop_jobs(trial, jobs, running, f"trial {trial.number} {'diverged' if job.status == 'diverged' else 'failed'}")
            if job.status == "diverged":
                self._diverged(trial, frozen, job, what)
            else:
                self._fail(trial, what)
            return
        mine = frame[frame["job_id"].isin(ids)]
        unscored = trial_jobs.missing_scores(mine, self.tune)
        if unscored:
            self._stop_jobs(trial, jobs, running, f"trial {trial.number} failed")
            self._fail(trial, f"job {unscored[0]} has evaluations without a {self.tune.file.score} score (its "
                              "dataset has no reference returns); set `score: raw` in a new study")
            return
        reported = dict(frozen.intermediate_values)
        if reported and frozen.number not in self._resumed_checked and trial.should_prune():
            self._prune(trial, jobs, max(reported), reported[max(reported)], running)  # resumed after a report
            return
        self._resumed_checked.add(frozen.number)
        for step in trial_jobs.common_steps(mine, ids):
            if step in reported:
                continue
            value = float(trial_jobs.job_scores(mine, self.tune, up_to=step).mean())
            trial.report(value, step)
            reported[step] = value
            if trial.should_prune():
                self._prune(trial, jobs, step, value, running)
                return
        statuses = {job.status for job in jobs}
        if "pruned" in statuses:
            self._tell(trial, TrialState.PRUNED, None, "pruned: its jobs were pruned (shared with a pruned trial)")
        elif statuses == {"done"} and self.tune.file.train.steps in reported:
            value = reported[self.tune.file.train.steps]
            self._tell(trial, TrialState.COMPLETE, value, f"complete: {value:.2f}{self._best_note(value)}")

    # ------------------------------------------------------------------ endings
    def _stop_jobs(self, trial, jobs, running: set[int], why: str) -> None:
        """Prune the trial's pending and running jobs that no other sweep or running trial has."""
        ids = [job.id for job in jobs if job.status in ("pending", "running")]
        others = [trial_jobs.label(n) for n in running if n != trial.number]
        keep = trial_jobs.shared_elsewhere(self.store.engine, ids, self.tune.name, others) if ids else set()
        mine = [job_id for job_id in ids if job_id not in keep]
        if mine:
            self.store.prune(JobFilter(job_ids=mine), f"study {self.tune.name}: {why}")

    def _prune(self, trial, jobs, step: int, value: float, running: set[int]) -> None:
        self._stop_jobs(trial, jobs, running, f"trial {trial.number} pruned at step {step}")
        trial.set_user_attr(PRUNED_ATTR, step)
        self._tell(trial, TrialState.PRUNED, None, f"pruned at step {step:,}: {value:.2f}")

    def _diverged(self, trial, frozen, job, why: str) -> None:
        """Pruned at the step the diverged job reached, with the trial's last value: a bad region to TPE."""
        reported = dict(frozen.intermediate_values)
        step = max(int(job.steps_done), max(reported, default=0))
        if reported and step not in reported:
            trial.report(reported[max(reported)], step)
        trial.set_user_attr(DIVERGED_ATTR, why)
        trial.set_user_attr(PRUNED_ATTR, step)
        last = f": {reported[max(reported)]:.2f}" if reported else " (before its first evaluation)"
        self._tell(trial, TrialState.PRUNED, None, f"diverged at step {step:,}{last}: {why}")

    def _fail(self, trial, why: str) -> None:
        trial.set_user_attr(FAILURE_ATTR, why)
        self._tell(trial, TrialState.FAIL, None, f"failed: {why}")

    def _tell(self, trial, state: TrialState, value: float | None, what: str) -> None:
        self.study.tell(trial, value, state=state)
        self._live.pop(trial.number, None)
        self.out(f"trial {trial.number} {what}")

    def _best_note(self, value: float) -> str:
        complete = [t.value for t in self._trials() if t.state == TrialState.COMPLETE]
        return " (best so far)" if all(value > other for other in complete) else ""

    # ------------------------------------------------------------------ asking
    def _ask_more(self) -> None:
        while self.asking() and self.pending_jobs() < self.capacity:
            trials = self._trials()
            waiting = [t.number for t in trials if t.state == TrialState.WAITING]  # ask() takes these first
            number = min(waiting) if waiting else len(trials)
            self.study.sampler = make_sampler(self.tune.sampler, number, self.tune.space)
            trial = self.study.ask()
            self._live[trial.number] = trial
            self._resumed_checked.add(trial.number)
            self._prepare(trial)

    def _prepare(self, trial: optuna.trial.Trial) -> None:
        """Draw the trial's parameters (those it has are kept), then plan its jobs with every other trial's."""
        try:
            for param in self.tune.space:
                param.did_you_mean(trial)
            trial_jobs.trial_choices(self.tune, trial.params)
        except ChoiceError as error:
            self._fail(trial, str(error))
            return
        result = self.plan()
        specs = {spec.config_hash for spec in self._specs_of(trial.number, trial.params)}
        new = len(specs & set(result.new_hashes))
        values = ", ".join(f"{key}={value_text(value)}"
                           for key, value in trial_jobs.trial_values(self.tune, trial.params).items())
        self.out(f"trial {trial.number}: {values} ({len(specs)} jobs, {new} new)")

    def plan(self):
        """Plan the jobs of every trial with parameters into the study's sweep, in one transaction."""
        specs = []
        for frozen in self._trials():
            if frozen.state != TrialState.WAITING and trial_jobs.has_every_param(self.tune, frozen.params):
                specs += self._specs_of(frozen.number, frozen.params)
        train = self.tune.file.train
        return self.store.plan_sweep(self.tune.name, self.tune.text, specs, running_window=train.running_window,
                                     eval_every=train.eval_every)

    def _specs_of(self, number: int, params) -> list:
        try:
            choices = trial_jobs.trial_choices(self.tune, params)
        except ChoiceError:
            return []  # a failed trial: no jobs
        return trial_jobs.trial_specs(self.tune, number, choices)


class _Ticking:
    """The pool's display: ticks the tuner (at most once a second) and prints the pool's progress lines."""

    def __init__(self, tuner: Tuner, display: PlainDisplay):
        self.tuner, self.display, self.last = tuner, display, 0.0

    def update(self, pool, force: bool = False) -> None:
        if time.monotonic() - self.last >= 1.0:
            self.tuner.tick()
            self.last = time.monotonic()
        self.display.update(pool, force=force)


def run(tuner: Tuner, db_url: str, workers: int, lease: float, poll_seconds: float = 2.0,
        worker_args: list[str] | None = None) -> int:
    """Drive the study to its end with a local pool of `workers` (0: the jobs are trained elsewhere, by
    `ablate submit` or `ablate worker`), each started with `worker_args` too (its --mirror flags); returns the exit code
    (130: interrupted, 1: workers kept dying, the disk is full, or too many trials failed)."""
    name = tuner.tune.name
    options = PoolOptions(workers=workers, filter_args=["--sweep", name, *(worker_args or [])], lease_seconds=lease)
    ticking = None
    try:
        while not tuner.tick():
            if workers == 0 or tuner.pending_jobs() == 0:
                time.sleep(poll_seconds)  # the jobs are held by workers elsewhere
                continue
            pool = Pool(db_url, tuner.store, options, JobFilter(sweep=name), sweep=name)
            ticking = ticking or _Ticking(tuner, PlainDisplay())
            pool.run(ticking)
            if pool.interrupts:
                return 130
            if pool.failed_slots or pool.disk_full:
                tuner.out(f"stopped: {'the disk is full' if pool.disk_full else 'workers kept dying at start'}; "
                          f"see the logs in {pool.logs}")
                return 1
    except KeyboardInterrupt:  # only without a local pool: the pool handles Ctrl-C itself
        return 130
    if tuner.gave_up():
        tuner.out(f"stopped asking: {tuner.failures()} trials failed (see their ablate.failure attributes)")
        return 1
    return 0

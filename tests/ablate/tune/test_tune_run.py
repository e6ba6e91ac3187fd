"""`ablate tune` end to end with real training (tiny BC: 32-32 nets, batch 32, 300 steps, 2 evaluation
episodes on a small D4RL-format Hopper file): a study finishes, prunes and ranks; a killed study resumes;
the best trial becomes a baseline `ablate plan` accepts; a job pruned while it runs stops its worker.

Determinism: the study runs on one worker, so a trial's jobs run one after the other in the order they were
planned, and the first step of a trial is judged only after every earlier trial has ended (the tuner reads
statuses after rows). The first three trials are enqueued: two good learning rates (1e-3 and 5e-4: ~2
normalised) and a clearly bad one (3.0: the hopper falls at once, ~0.6 at every evaluation, below any other
here), and the median pruner prunes nothing before two trials are complete. So trials 0 and 1 complete
(the importances need two), trial 2 is pruned at its first step whatever the CPU's speed, and the best
trial is a good one; the sampled trials 3-5 may land anywhere.
"""

from __future__ import annotations

import os
import signal

import optuna
import pytest
from optuna.trial import TrialState

from ablate.cli import main as cli_main
from ablate.tune import trials as trial_jobs
from ablate.tune.storage import optuna_storage
from db import JobFilter, open_store
from tests.ablate.run.helpers import (
    ablate,
    eval_steps,
    finish,
    interrupt,
    jobs,
    plan,
    wait_until,
    write_sweep,
)

pytestmark = pytest.mark.slow

TUNE = """\
study: {study}
baseline: {{preset: bc, batch_size: 32, hidden_dims: [32, 32]}}
space:
  policy_lr: {{low: 1e-4, high: 3.0, log: true}}
enqueue:
  - {{policy_lr: 1e-3}}
  - {{policy_lr: 5e-4}}
  - {{policy_lr: 3.0}}
datasets: ["d4rl:{dataset}"]
seeds: 2
trials: 6
sampler: {{seed: 0}}
pruner: {{type: median, startup_trials: 2}}
train: {{steps: 300, eval_every: 100, eval_episodes: 2, running_window: 3}}
"""


def write_tune(folder, dataset, study: str = "bc-lr"):
    path = folder / "tune.yaml"
    path.write_text(TUNE.format(study=study, dataset=dataset))
    return path


def tune(path, url: str, *extra: str):
    return ablate("tune", str(path), "--workers", "1", "--lease", "6", "--db", url, *extra)


def load(url: str, study: str = "bc-lr") -> optuna.Study:
    return optuna.load_study(study_name=study, storage=optuna_storage(url))


def cli(*args: str) -> int:
    with pytest.raises(SystemExit) as done:
        cli_main(list(args))
    return done.value.code


@pytest.fixture(scope="module")
def finished(tmp_path_factory, hopper_file):
    """A 6-trial study run to its end by `ablate tune`: (folder, url, its output)."""
    folder = tmp_path_factory.mktemp("tune")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ABLATE_HOME", str(folder / "home"))
        patch.setenv("MUJOCO_GL", "egl")
        url = f"sqlite:///{folder / 'ablate.db'}"
        code, output = finish(tune(write_tune(folder, hopper_file), url), timeout=900)
        assert code == 0, output
        yield folder, url, output


def test_a_study_finishes_prunes_the_bad_learning_rate_early_and_ranks_a_good_trial_first(finished, capsys):
    folder, url, output = finished
    study = load(url)
    assert [t.number for t in study.trials] == [0, 1, 2, 3, 4, 5]
    assert all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in study.trials), output
    assert [t.state for t in study.trials[:2]] == [TrialState.COMPLETE] * 2
    bad = study.trials[2]
    assert bad.params == {"policy_lr": 3.0} and bad.state == TrialState.PRUNED
    assert bad.last_step == 100 < 300  # stopped at its first evaluation, not at the end
    assert "trial 2 pruned at step 100" in output
    best = study.best_trial
    assert best.params["policy_lr"] != 3.0 and best.value > bad.value
    with open_store(url) as store:
        for trial in study.trials:
            listed = trial_jobs.study_jobs(store.engine, "bc-lr")[trial.number]
            assert len(listed) == 2
            wanted = {"done"} if trial.state == TrialState.COMPLETE else {"done", "pruned"}
            assert {job.status for job in listed} <= wanted
        for job in store.jobs(JobFilter(sweep="bc-lr", status="pruned")):
            steps = [row.step for row in store.evals(job.id)]
            assert steps == sorted(set(steps))  # rows kept as written, each step once

    assert cli("report", "--study", "bc-lr", "--db", url) == 0
    text = capsys.readouterr().out
    first = text.splitlines()[3].split()  # under the note, the header and the rule
    assert first[:3] == ["1", str(best.number), "complete"]
    assert "parameter importances" in text and "policy_lr" in text


def test_best_write_gives_a_baseline_that_ablate_plan_accepts_with_the_trials_own_jobs(finished, capsys):
    folder, url, output = finished
    written = folder / "best.yaml"
    assert cli("tune", str(folder / "tune.yaml"), "--db", url, "--best", "--write", str(written)) == 0
    shown = capsys.readouterr().out
    best = load(url).best_trial
    assert f"is trial {best.number}" in shown and "+- " in shown and "mean and s.d. over 2 seeds" in shown
    assert "baseline:\n  preset: bc\n  label: bc-tuned\n" in shown
    assert cli("plan", str(written), "--db", url) == 0
    assert "0 new jobs, 2 already there" in capsys.readouterr().out  # exactly the best trial's configuration
    with open_store(url) as store:
        trial = {job.id for job in trial_jobs.study_jobs(store.engine, "bc-lr")[best.number]}
        assert {job.id for job in store.jobs(JobFilter(sweep="bc-lr-best"))} == trial


def test_ctrl_c_then_a_kill_mid_study_and_running_again_completes_each_trial_once(tmp_path, home, hopper_file):
    url = f"sqlite:///{tmp_path / 'ablate.db'}"
    path = write_tune(tmp_path, hopper_file, study="stopped")

    def training(number: int):
        def started() -> bool:
            if not (tmp_path / "ablate.optuna.log").exists():  # made after the database's schema
                return False
            with open_store(url) as store:
                listed = trial_jobs.study_jobs(store.engine, "stopped").get(number, [])
            return any(eval_steps(url, job.id) for job in listed)
        return started

    process = tune(path, url)
    wait_until(training(1), timeout=600, what="trial 1's first evaluation")
    interrupt(process)  # Ctrl-C: the workers finish their chunk and give their jobs back
    code, output = finish(process)
    assert code == 130, output
    assert not jobs(url, sweep="stopped", status="running")
    assert any(trial.state == TrialState.RUNNING for trial in load(url, "stopped").trials)

    process = tune(path, url)
    wait_until(training(3), timeout=600, what="trial 3's first evaluation")
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert any(trial.state == TrialState.RUNNING for trial in load(url, "stopped").trials)
    # Its workers notice the tuner is gone at their next heartbeat and give their jobs back.
    wait_until(lambda: not jobs(url, sweep="stopped", status="running"), timeout=120, what="jobs given back")

    code, output = finish(tune(path, url), timeout=900)
    assert code == 0, output
    study = load(url, "stopped")
    assert [t.number for t in study.trials] == [0, 1, 2, 3, 4, 5]  # none lost, none asked twice
    assert all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in study.trials)
    assert study.trials[2].state == TrialState.PRUNED and study.trials[2].last_step == 100
    with open_store(url) as store:
        assert set(trial_jobs.study_jobs(store.engine, "stopped")) == {0, 1, 2, 3, 4, 5}
        assert {job.status for job in store.jobs(JobFilter(sweep="stopped"))} <= {"done", "pruned"}


def test_a_job_pruned_while_it_runs_stops_its_worker_at_the_next_chunk(tmp_path, home, hopper_file):
    url = f"sqlite:///{tmp_path / 'p.db'}"
    plan(write_sweep(tmp_path, hopper_file, steps=1_000_000, eval_every=100), url)  # far too long to finish
    [job] = jobs(url)
    worker = ablate("worker", "--db", url, "--lease", "6")  # a heartbeat every second
    wait_until(lambda: len(eval_steps(url, job.id)) >= 2, what="two evaluations")
    with open_store(url) as store:
        assert store.prune(JobFilter(job_ids=[job.id]), "trial 0 pruned at step 100") == 1
    code, output = finish(worker, timeout=120)
    assert code == 0, output
    [pruned] = jobs(url)
    assert pruned.status == "pruned" and pruned.error == "trial 0 pruned at step 100"
    steps = eval_steps(url, job.id)
    assert len(steps) >= 2 and steps[-1] < 1_000_000  # its rows stay; it stopped long before the end
    assert steps == list(range(100, steps[-1] + 1, 100))

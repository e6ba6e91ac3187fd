"""`ablate tune --workers 0 --pending N` beside `ablate submit --slurm --workers 2 --sweep STUDY`, and the one
command `ablate tune FILE --slurm --workers 2`, on the real single-node Slurm and PostgreSQL: the array trains
the study's trials to the end. The tuner is paused
(SIGSTOP: it keeps its study lock) once it has planned the first trial, so the tasks train those jobs and
then find nothing pending and nothing running: they stay because the study is being tuned (--linger's
study rule), where before both exited and the resumed tuner's next trials had no worker left. The database URL carries a
password (the tests' server trusts local connections and ignores it): no process's command line and no file
of the submission shows it, and the tasks still connect."""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

import pytest

from db import open_store
from tests.ablate.cluster.helpers import submit, task_logs, task_of
from tests.ablate.run.helpers import ablate, finish, jobs, wait_until

pytestmark = [pytest.mark.xdist_group("slurm"), pytest.mark.slow]

PASSWORD = "hunter2-not-shown"
TUNE = """\
study: lr-slurm
baseline: {{preset: bc, batch_size: 32, hidden_dims: [32, 32]}}
space:
  policy_lr: [1e-3, 5e-4, 2e-3]
datasets: ["d4rl:{dataset}"]
seeds: 2
trials: 3
sampler: {{type: grid}}
pruner: {{type: none}}
train: {{steps: 300, eval_every: 100, eval_episodes: 2, running_window: 2}}
"""


def _command_lines() -> list[str]:
    lines = []
    for entry in Path("/proc").iterdir():
        try:
            lines.append((entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace"))
        except OSError:
            continue
    return lines


def test_a_tuner_without_workers_and_a_slurm_array_finish_a_study_and_no_command_line_shows_the_password(
        slurm, pg_url, tmp_path, home, hopper_file):
    url = pg_url.replace("postgresql+psycopg://postgres@", f"postgresql+psycopg://postgres:{PASSWORD}@", 1)
    assert PASSWORD in url
    (tmp_path / "tune.yaml").write_text(TUNE.format(dataset=hopper_file))
    tuner = ablate("tune", str(tmp_path / "tune.yaml"), "--workers", "0", "--pending", "1", "--db", url)
    wait_until(lambda: any(job.status == "pending" for job in jobs(pg_url)), timeout=120, what="the first trial")
    os.kill(tuner.pid, signal.SIGSTOP)
    array, folder, output = submit("--slurm", "--workers", "2", "--sweep", "lr-slurm", "--db", url)
    seen = []
    try:
        wait_until(lambda: seen.extend(_command_lines()) or all(job.status == "done" for job in jobs(pg_url)),
                   timeout=300, what="the first trial's jobs")
        time.sleep(8)  # several of the workers' polls with nothing pending and nothing running
        tasks = [task for task in slurm.jobs() if task.startswith(f"{array}_")]
        assert len(tasks) == 2, (tasks, task_logs(folder))  # both still there, waiting for the study
    finally:
        os.kill(tuner.pid, signal.SIGCONT)
    try:
        wait_until(lambda: seen.extend(_command_lines()) or tuner.poll() is not None, timeout=400,
                   what="the study to end")
    except BaseException:
        print(task_logs(folder), slurm.logs(), [(j.id, j.status, j.worker) for j in jobs(pg_url)], sep="\n")
        raise
    code, tuned = finish(tuner)
    assert code == 0, tuned
    assert "study lr-slurm: 3 complete" in tuned
    finished = jobs(pg_url)
    assert len(finished) == 6 and all(job.status == "done" and job.attempts == 1 for job in finished)
    assert {job.worker.split(":")[1] for job in finished} == {f"{array}_0", f"{array}_1"}  # both stayed busy
    wait_until(lambda: not any(task.startswith(f"{array}_") for task in slurm.jobs()), timeout=120,
               what="the array's tasks to end with the study")
    assert any("ablate worker" in line or "-m ablate worker" in line for line in seen)  # the workers were seen
    assert not any(PASSWORD in line for line in seen if "ablate" in line and " tune " not in line)
    assert (folder.stat().st_mode & 0o077) == 0  # the submission's folder: this user's only
    for path in folder.rglob("*"):
        if path.is_file():
            assert PASSWORD.encode() not in path.read_bytes(), path


def test_tune_slurm_submits_the_studys_array_itself_and_both_tasks_train_its_trials_to_the_end(
        slurm, pg_url, tmp_path, home, hopper_file):
    (tmp_path / "tune.yaml").write_text(TUNE.format(dataset=hopper_file).replace("lr-slurm", "lr-one"))
    runs = tmp_path / "runs"
    code, output = finish(ablate("tune", str(tmp_path / "tune.yaml"), "--slurm", "--workers", "2", "--db", pg_url,
                                 "--mirror", f"tensorboard:{runs}"), timeout=600)
    assert code == 0, output
    assert "2 jobs kept pending for the Slurm array's 2 tasks of 1 worker" in output
    array = re.search(r"^submitted array (\d+): 2 tasks of 1 worker .* in sweep 'lr-one'$", output, re.M)
    assert array, output
    assert "study lr-one: 3 complete" in output
    finished = jobs(pg_url)
    assert len(finished) == 6 and all(job.status == "done" and job.attempts == 1 for job in finished)
    assert {task_of(job.worker) for job in finished} == {f"{array[1]}_0", f"{array[1]}_1"}  # both stayed busy
    wait_until(lambda: not any(task.startswith(f"{array[1]}_") for task in slurm.jobs()), timeout=120,
               what="the array's tasks to end with the study")
    # the array's workers mirrored every trial's jobs (make setup installs the tensorboard extra)
    from tests.ablate.mirror.readers import tensorboard_hparams, tensorboard_scalars

    folders = {tensorboard_hparams(event.parent)["job_id"]: event.parent for event in runs.rglob("*tfevents*")}
    assert sorted(folders) == sorted(job.id for job in finished)
    with open_store(pg_url) as store:
        for job in finished:
            steps = [row.step for row in store.evals(job.id)]
            assert [step for step, _ in tensorboard_scalars(folders[job.id])["eval/return_mean"]] == steps

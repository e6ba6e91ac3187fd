"""`ablate submit --local N`: the same tasks through submitit's local executor, on this machine."""

from __future__ import annotations

import os
import signal

import pytest

from tests.ablate.cluster.helpers import kill_tree, submit, task_logs, worker_log_lines
from tests.ablate.run.helpers import eval_steps, jobs, plan, wait_until, write_sweep


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.slow
def test_submit_local_finishes_a_sweep_on_sqlite_each_job_once(
        tmp_path, home, hopper_file):
    url = f"sqlite:///{tmp_path / 'local.db'}"
    plan(write_sweep(tmp_path, hopper_file, seeds=2, steps=300), url)
    pids, folder, output = submit("--local", "2", "--db", url)
    controllers = [int(pid) for pid in pids.split(", ")]
    try:
        assert len(controllers) == 2 and "kill " in output
        try:
            wait_until(lambda: all(job.status == "done" for job in jobs(url)), timeout=300, what="every job done")
        except BaseException:
            print(task_logs(folder))
            raise
        for job in jobs(url):
            assert job.attempts == 1 and eval_steps(url, job.id) == [100, 200, 300]
            assert len(worker_log_lines(folder, job.id)) == 1
        wait_until(lambda: not any(_alive(pid) for pid in controllers), timeout=120, what="the local jobs to end")
    finally:
        for pid in controllers:
            kill_tree(pid)


@pytest.mark.slow
def test_submit_local_with_pack_trains_the_jobs_of_a_task_as_one_pack(tmp_path, home, hopper_file):
    url = f"sqlite:///{tmp_path / 'packed.db'}"
    plan(write_sweep(tmp_path, hopper_file, seeds=2, steps=300), url)
    pids, folder, _ = submit("--local", "1", "--pack", "2", "--db", url)
    try:
        try:
            wait_until(lambda: all(job.status == "done" for job in jobs(url)), timeout=300, what="every job done")
        except BaseException:
            print(task_logs(folder))
            raise
        assert [(job.attempts, job.pack_size) for job in jobs(url)] == [(1, 2), (1, 2)]
        assert all(eval_steps(url, job.id) == [100, 200, 300] for job in jobs(url))
    finally:
        for pid in pids.split(", "):
            kill_tree(int(pid))


@pytest.mark.slow
def test_sigterm_to_a_local_job_gives_its_job_back_without_counting_the_attempt(tmp_path, home, hopper_file):
    url = f"sqlite:///{tmp_path / 'local.db'}"
    plan(write_sweep(tmp_path, hopper_file, steps=20_000), url)
    [job] = jobs(url)
    pid, folder, _ = submit("--local", "1", "--db", url)
    controller = int(pid)
    try:
        wait_until(lambda: len(eval_steps(url, job.id)) >= 2, timeout=300, what="two evaluations")
        os.kill(controller, signal.SIGTERM)  # submitit's controller passes it on to the task
        wait_until(lambda: not _alive(controller), timeout=120, what="the local job to end")
        [released] = jobs(url)
        assert released.status == "pending" and released.attempts == 0 and released.worker is None
        [line] = worker_log_lines(folder, job.id)
        assert "stopped" in line
    finally:
        kill_tree(controller)

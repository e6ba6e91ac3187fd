"""Datasets on demand: plan then run on a fresh $ABLATE_HOME makes the missing dataset (once, across workers)
and finishes every job; a worker whose dataset another process is making takes other jobs, then waits."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import pytest

from ablate.data import load_dataset
from ablate.data.factory import dataset_lock
from ablate.data.names import parse
from ablate.ondemand import Reporter, Stopped
from tests.ablate.run.helpers import ROOT, ablate, finish, interrupt, jobs, plan, wait_until

# the dataset factory shrunk to seconds (tests/ablate/data/test_data_factory.py's TINY), as a sweep writes it
TINY_MAKE = ("make:\n  size: 300\n  generator: {train_steps: 1500, warmup_steps: 500, update_every: 250, "
             "eval_every: 500, n_envs: 2, eval_episodes: 2, reference_episodes: 2, rollout_envs: 2, "
             "max_episode_steps: 40, sac: {hidden_dims: [16, 16], batch_size: 32}}\n")


def sweep(tmp_path, datasets: list[str], seeds: int = 1):
    path = tmp_path / "od.yaml"
    path.write_text("name: od\nalgo: bc\nbaseline: {preset: bc, batch_size: 32, hidden_dims: [32, 32]}\n"
                    f"datasets: {json.dumps(datasets)}\nseeds: {seeds}\n"
                    "train: {steps: 100, eval_every: 100, eval_episodes: 2, running_window: 1}\n" + TINY_MAKE)
    return path


def logs(home) -> dict[str, str]:
    return {path.name: path.read_text() for path in sorted((home / "logs").glob("*.log"))}


@pytest.mark.slow
def test_plan_then_run_on_a_fresh_home_makes_the_dataset_once_across_two_workers_and_finishes_every_job(
        tmp_path, home):
    url = f"sqlite:///{tmp_path / 'od.db'}"
    plan(sweep(tmp_path, ["gym:hopper/medium"], seeds=2), url)  # two jobs, one missing dataset
    code, output = finish(ablate("run", "--workers", "2", "--db", url), timeout=600)
    assert code == 0, output
    assert "2/2 jobs done" in output
    assert all(job.status == "done" and job.attempts == 1 for job in jobs(url))
    made = load_dataset("gym:hopper/medium")  # with the sweep's recipe, not the 1M-step default
    assert len(made) == 300 and made.metadata["generator"]["train_steps"] == 1500
    texts = logs(home)
    makers = [name for name, text in texts.items() if "making dataset gym:hopper/medium: SAC on" in text]
    assert len(makers) == 1, texts  # made once; the other worker waited for it, or found it made
    assert all(text.count("SAC on gym:Hopper-v5: ") <= 1 for text in texts.values())
    assert "making dataset gym:hopper/medium: roll out medium 300/300" in texts[makers[0]]


@pytest.mark.slow
def test_a_worker_takes_other_jobs_while_another_process_makes_its_dataset_then_waits_and_ctrl_c_gives_it_back(
        tmp_path, home, hopper_file):
    url = f"sqlite:///{tmp_path / 'w.db'}"
    plan(sweep(tmp_path, ["gym:hopper/medium", f"d4rl:{hopper_file}"]), url)
    [made_here] = jobs(url, dataset="gym:hopper/medium")
    [on_file] = jobs(url, dataset=f"d4rl:{hopper_file}")
    with dataset_lock(parse("gym:hopper/medium"), wait=True):  # another process is making it
        worker = ablate("worker", "--db", url, "--name", "w-test")
        wait_until(lambda: jobs(url, dataset="gym:hopper/medium")[0].activity is not None
                   and jobs(url, dataset=f"d4rl:{hopper_file}")[0].status == "done", timeout=300,
                   what="the d4rl job done and the other waiting")
        waiting = jobs(url, dataset="gym:hopper/medium")[0]
        assert waiting.status == "running" and waiting.worker == "w-test"
        assert waiting.activity == "waiting for dataset gym:hopper/medium, which another process is making"
        status = subprocess.run([sys.executable, "-m", "ablate", "status", "--db", url], cwd=ROOT,
                                capture_output=True, text=True, env={**os.environ, "COLUMNS": "200"})
        assert f"od: w-test: {waiting.activity}" in status.stdout, status.stdout
        interrupt(worker)
        code, output = finish(worker)
    assert code == 130, output
    given_back = jobs(url, job_ids=[made_here.id])[0]
    assert (given_back.status, given_back.attempts, given_back.worker) == ("pending", 0, None)
    assert jobs(url, job_ids=[on_file.id])[0].status == "done"
    assert "being made by another process: taking another job meanwhile" in output
    assert "making dataset" not in output  # it never made it itself
    assert not (home / "datasets" / "ablate" / "gym-hopper").exists()


def test_the_reporter_writes_the_activity_per_percent_logs_per_tenth_and_stops_the_making():
    written, logged, stop = [], [], threading.Event()
    report = Reporter(parse("dmc:cartpole-swingup/medium"), written.append, logged.append, stop)
    for done in range(0, 1001, 5):
        report("SAC on dmc:cartpole-swingup", done, 1000)
    report("roll out medium", 120, 100)  # the last episode runs past the size
    assert len(written) == 102 and len(logged) == 12
    assert logged[1] == "making dataset dmc:cartpole-swingup/medium: SAC on dmc:cartpole-swingup 100/1,000"
    assert written[-1] == "making dataset dmc:cartpole-swingup/medium: roll out medium 100/100"
    stop.set()
    with pytest.raises(Stopped, match="dmc:cartpole-swingup/medium"):
        report("roll out medium", 10, 100)


def test_plan_says_the_first_job_makes_a_missing_dataset_with_the_sweeps_recipe(tmp_path, home, capsys):
    from ablate.cli import main

    with pytest.raises(SystemExit) as done:
        main(["plan", str(sweep(tmp_path, ["gym:hopper/medium"])), "--db", f"sqlite:///{tmp_path / 'p.db'}"])
    assert done.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "datasets still to be made (1): the first job that needs one makes it before it trains" in out
    assert "ablate data make gym:hopper --levels medium --size 300" in out
    [job] = jobs(f"sqlite:///{tmp_path / 'p.db'}")
    assert job.config["make"]["size"] == 300 and job.config["make"]["generator"]["train_steps"] == 1500

"""`--mirror tensorboard`: real workers write event files that TensorBoard's own reader reads back equal to the
database's rows; a resumed job adds no point twice; a mirror that fails never fails the job."""

from __future__ import annotations

import pytest

from db import open_store
from tests.ablate.mirror.readers import tensorboard_hparams, tensorboard_scalars
from tests.ablate.run.helpers import ablate, finish, jobs, plan, write_sweep

pytest.importorskip("tensorboardX", reason="the tensorboard extra is not installed (pip install 'ablate[tensorboard]')")
pytest.importorskip("tensorboard", reason="the tensorboard extra is not installed (pip install 'ablate[tensorboard]')")

RUN = ("t", "bc", "d4rl:hopper-random-v2", "seed0")


def test_a_worker_mirrors_each_evaluation_and_its_chunk_losses_to_one_run_per_job(tmp_path, home, hopper_file):
    url = f"sqlite:///{tmp_path / 'a.db'}"
    plan(write_sweep(tmp_path, hopper_file), url)
    runs = tmp_path / "runs"
    code, output = finish(ablate("run", "--workers", "1", "--plain", "--db", url, "--mirror", f"tensorboard:{runs}"))
    assert code == 0, output
    assert f"mirroring to tensorboard {runs}" in output
    logs = "".join(path.read_text() for path in (home / "logs").rglob("*.log"))
    assert "mirror tensorboard off" not in logs, logs
    [job] = jobs(url)
    with open_store(url) as store:
        rows = store.evals(job.id)
    folder = runs.joinpath(*RUN)
    scalars = tensorboard_scalars(folder)
    assert scalars["eval/return_mean"] == [(row.step, pytest.approx(row.return_mean, rel=1e-6)) for row in rows]
    assert scalars["eval/return_std"] == [(row.step, pytest.approx(row.return_std, rel=1e-5, abs=1e-6))
                                          for row in rows]
    assert [step for step, _ in scalars["eval/normalized_score"]] == [100, 200, 300]
    losses = [tag for tag in scalars if tag.startswith("train/")]
    assert losses and all([step for step, _ in scalars[tag]] == [100, 200, 300] for tag in losses)
    hparams = tensorboard_hparams(folder)
    assert hparams["algo"] == "bc" and hparams["seed"] == 0 and hparams["variant"] == "bc"
    assert hparams["job_id"] == job.id and hparams["batch_size"] == 32 and hparams["train.steps"] == 300


@pytest.mark.slow
def test_the_members_of_a_pack_each_mirror_their_own_evaluations_and_losses(tmp_path, home, hopper_file):
    url = f"sqlite:///{tmp_path / 'p.db'}"
    plan(write_sweep(tmp_path, hopper_file, seeds=2), url)
    runs = tmp_path / "runs"
    code, output = finish(ablate("worker", "--db", url, "--pack", "2", "--mirror", f"tensorboard:{runs}"))
    assert code == 0, output
    both = jobs(url)
    assert [job.pack_size for job in both] == [2, 2]
    losses = []
    for job in both:
        with open_store(url) as store:
            rows = store.evals(job.id)
        scalars = tensorboard_scalars(runs.joinpath(*RUN[:3], f"seed{job.seed}"))
        assert scalars["eval/return_mean"] == [(row.step, pytest.approx(row.return_mean, rel=1e-6)) for row in rows]
        losses.append([value for tag in sorted(scalars) if tag.startswith("train/") for _, value in scalars[tag]])
    assert losses[0] and losses[0] != losses[1]  # each member's own chunk losses, not the pack's first


@pytest.mark.slow
def test_submit_local_workers_mirror_their_jobs_too(tmp_path, home, hopper_file):
    from tests.ablate.cluster.helpers import kill_tree, submit, task_logs
    from tests.ablate.run.helpers import wait_until

    url = f"sqlite:///{tmp_path / 'local.db'}"
    plan(write_sweep(tmp_path, hopper_file), url)
    runs = tmp_path / "runs"
    pids, folder, _ = submit("--local", "1", "--db", url, "--mirror", f"tensorboard:{runs}")
    try:
        try:
            wait_until(lambda: all(job.status == "done" for job in jobs(url)), timeout=300, what="the job done")
        except BaseException:
            print(task_logs(folder))
            raise
        [job] = jobs(url)
        with open_store(url) as store:
            steps = [row.step for row in store.evals(job.id)]
        scalars = tensorboard_scalars(runs.joinpath(*RUN))
        assert [step for step, _ in scalars["eval/return_mean"]] == steps == [100, 200, 300]
    finally:
        for pid in pids.split(", "):
            kill_tree(int(pid))


@pytest.mark.slow
def test_a_tuned_studys_workers_mirror_every_trials_jobs(tmp_path, home, hopper_file):
    from tests.ablate.tune.test_tune_run import write_tune

    url = f"sqlite:///{tmp_path / 'a.db'}"
    runs = tmp_path / "runs"
    code, output = finish(ablate("tune", str(write_tune(tmp_path, hopper_file)), "--trials", "1", "--workers", "1",
                                 "--db", url, "--mirror", f"tensorboard:{runs}"), timeout=600)
    assert code == 0, output
    assert f"mirroring to tensorboard {runs}" in output
    trial_jobs = jobs(url)
    assert len(trial_jobs) == 2 and {job.status for job in trial_jobs} == {"done"}
    for job in trial_jobs:
        with open_store(url) as store:
            rows = store.evals(job.id)
        [folder] = runs.glob(f"bc-lr/*/d4rl:hopper-random-v2/seed{job.seed}")
        scalars = tensorboard_scalars(folder)
        assert scalars["eval/return_mean"] == [(row.step, pytest.approx(row.return_mean, rel=1e-6)) for row in rows]

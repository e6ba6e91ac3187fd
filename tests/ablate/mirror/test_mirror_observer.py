"""The observer on real trackers' files and a real SQLite store, without training: no point twice across
attempts (a replayed chunk, a new worker), a tracker failing mid-run switched off with one line."""

from __future__ import annotations

import pytest

from ablate.job import JobConfig
from ablate.mirror import open_mirror
from ablate.mirror.names import shown_dataset
from ablate.trainer import Result
from db import open_store
from tests.ablate.mirror.readers import tensorboard_scalars, wandb_run
from tests.ablate.run.helpers import jobs, plan, write_sweep

LOSSES = {"actor_loss": 0.5}


@pytest.fixture
def planned(tmp_path, home, hopper_file):
    url = f"sqlite:///{tmp_path / 'a.db'}"
    plan(write_sweep(tmp_path, hopper_file), url)
    [job] = jobs(url)
    with open_store(url) as store:
        yield store, job, JobConfig.parse(job.config)


def evaluate(mirror, job, config, step: int, value: float) -> None:
    mirror.evaluated(job, config, step, [value, value + 2.0], None, lambda: {**LOSSES, "batch": [1.0, 2.0]})


def test_tensorboard_a_resumed_job_adds_only_later_points_and_a_replayed_chunk_none(planned, tmp_path):
    pytest.importorskip("tensorboard")
    store, job, config = planned
    lines = []
    first = open_mirror([f"tensorboard:{tmp_path / 'runs'}"], store.engine, "t", lines.append)
    evaluate(first, job, config, 100, 1.0)
    evaluate(first, job, config, 200, 2.0)
    evaluate(first, job, config, 200, 2.0)  # the chunk replayed after a crash between its row and checkpoint
    first.ended(job.id, Result("stopped", 200))
    second = open_mirror([f"tensorboard:{tmp_path / 'runs'}"], store.engine, "t", lines.append)  # a new worker
    evaluate(second, job, config, 200, 2.0)  # resumed from the checkpoint of step 100: step 200 again
    evaluate(second, job, config, 300, 3.0)
    second.ended(job.id, Result("done", 300))
    folder = tmp_path / "runs" / "t" / "bc" / "d4rl:hopper-random-v2" / "seed0"
    assert len(list(folder.glob("*tfevents*"))) == 2  # one event file per attempt, one run
    scalars = tensorboard_scalars(folder)
    assert scalars["eval/return_mean"] == [(100, 2.0), (200, 3.0), (300, 4.0)]
    assert scalars["eval/return_std"] == [(100, 1.0), (200, 1.0), (300, 1.0)]
    assert scalars["train/actor_loss"] == [(100, 0.5), (200, 0.5), (300, 0.5)]
    assert "train/batch" not in scalars and "eval/normalized_score" not in scalars  # not scalars / no reference
    assert lines == []


def test_tensorboard_two_databases_with_one_sweep_mirror_into_one_folder_each_in_its_own_run(planned, tmp_path,
                                                                                            hopper_file):
    """The same sweep planned into a second database names its job's run as the first's: it gets a folder of
    its own (its run id's), not the first's ledger, so neither loses a point to the other."""
    pytest.importorskip("tensorboard")
    store, job, config = planned
    other = tmp_path / "other"
    other.mkdir()
    url = f"sqlite:///{other / 'b.db'}"
    plan(write_sweep(other, hopper_file), url)
    [second_job] = jobs(url)
    runs, lines = tmp_path / "runs", []
    with open_store(url) as second_store:
        first = open_mirror([f"tensorboard:{runs}"], store.engine, "t", lines.append)
        second = open_mirror([f"tensorboard:{runs}"], second_store.engine, "t", lines.append)
        for step in (100, 200):
            evaluate(first, job, config, step, 1.0)
            evaluate(second, second_job, JobConfig.parse(second_job.config), step, 5.0)
        first.ended(job.id, Result("done", 200))
        second.ended(second_job.id, Result("done", 200))
    named = runs / "t" / "bc" / "d4rl:hopper-random-v2" / "seed0"
    [own] = [folder for folder in named.parent.iterdir() if folder != named]
    assert own.name.startswith("seed0-") and own.name.endswith(f"-{second_job.id}")
    assert tensorboard_scalars(named)["eval/return_mean"] == [(100, 2.0), (200, 2.0)]
    assert tensorboard_scalars(own)["eval/return_mean"] == [(100, 6.0), (200, 6.0)]
    assert lines == []


def test_wandb_a_resumed_job_continues_its_run_id_with_only_later_points(planned, tmp_path, monkeypatch):
    pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_DIR", str(tmp_path))
    store, job, config = planned
    lines = []
    for steps, outcome in (([100, 200, 200], "stopped"), ([200, 300], "done")):
        mirror = open_mirror(["wandb:proj"], store.engine, "t", lines.append)
        for step in steps:
            evaluate(mirror, job, config, step, step / 100)
        mirror.ended(job.id, Result(outcome, steps[-1]))
    attempts = [wandb_run(folder) for folder in sorted((tmp_path / "wandb").glob("offline-run-*"))]
    assert len(attempts) == 2 and attempts[0]["id"] == attempts[1]["id"]
    assert attempts[0]["id"].endswith(f"-{job.id}") and attempts[0]["name"] == "t/bc/d4rl:hopper-random-v2/seed0"
    assert [[row["_step"] for row in run["history"]] for run in attempts] == [[100, 200], [300]]
    assert attempts[1]["history"][0]["eval/return_mean"] == 4.0
    assert attempts[1]["history"][0]["train/actor_loss"] == 0.5
    assert [run["summary"]["outcome"] for run in attempts] == ["stopped", "done"]
    assert attempts[0]["config"]["algo"] == "bc" and attempts[0]["config"]["hidden_dims"] == "[32, 32]"
    assert attempts[0]["group"] == "t" and attempts[0]["project"] == "proj"
    assert lines == []


def test_a_tracker_failing_mid_run_is_logged_once_and_switched_off_while_the_job_goes_on(planned, tmp_path):
    pytest.importorskip("tensorboard")
    store, job, config = planned
    lines = []
    mirror = open_mirror([f"tensorboard:{tmp_path / 'runs'}"], store.engine, "t", lines.append)
    evaluate(mirror, job, config, 100, 1.0)
    ledger = next((tmp_path / "runs").rglob("ablate-mirrored.json"))
    ledger.unlink()
    ledger.mkdir()  # the next point's ledger cannot be written: an OSError inside the mirror
    for step in (200, 300):
        evaluate(mirror, job, config, step, 1.0)
    mirror.ended(job.id, Result("done", 300))
    assert len(lines) == 1 and lines[0].startswith("mirror tensorboard off for this worker: IsADirectoryError")
    assert "the database has every result" in lines[0]
    assert [step for step, _ in tensorboard_scalars(ledger.parent)["eval/return_mean"]] == [100, 200]


def test_a_tracker_that_cannot_start_on_this_machine_is_logged_once_and_left_out(planned, tmp_path):
    store, job, config = planned
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    lines = []
    mirror = open_mirror([f"tensorboard:{blocker / 'runs'}"], store.engine, "t", lines.append)
    for step in (100, 200):
        evaluate(mirror, job, config, step, 1.0)
    mirror.ended(job.id, Result("done", 200))
    mirror.close()
    assert len(lines) == 1 and lines[0].startswith("mirror tensorboard off for this worker:"), lines


@pytest.mark.parametrize("name, shown", [
    ("d4rl:/data/d4rl/hopper-medium-v2.hdf5", "d4rl:hopper-medium-v2"),
    ("minari:mujoco/hopper/medium-v0", "minari:mujoco/hopper/medium-v0"),
    ("dmc:cheetah-run", "dmc:cheetah-run"),
])
def test_a_run_shows_a_files_name_without_its_folder(name, shown):
    assert shown_dataset(name) == shown

"""`ablate status`, `retry` and `cancel` on a real database; bad selections are one-line user errors."""

from __future__ import annotations

import json

import pytest

from ablate.cli import main as cli_main
from db import JobFilter, open_store
from tests.ablate.run.helpers import jobs, plan, write_sweep


def cli(*args: str) -> int:
    with pytest.raises(SystemExit) as done:
        cli_main(list(args))
    return done.value.code


@pytest.fixture
def planned(tmp_path, hopper_file):
    url = f"sqlite:///{tmp_path / 's.db'}"
    plan(write_sweep(tmp_path, hopper_file, seeds=3, ablations="- {hidden_dims: [16, 16]}\n"), url)
    return url


def test_status_counts_jobs_per_sweep_as_json(planned, capsys):
    with open_store(planned) as store:
        job = store.claim("w", 60)
        store.heartbeat(job.id, "w", 60, steps_done=100, steps_per_sec=50.0)
    capsys.readouterr()
    assert cli("status", "--db", planned, "--json") == 0
    [row] = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert row["sweep"] == "t" and row["jobs"] == 6
    assert {k: v for k, v in row["counts"].items() if v} == {"pending": 5, "running": 1}
    assert row["remaining_steps"] == 6 * 300 - 100
    assert row["eta_seconds"] == pytest.approx((6 * 300 - 100) / 50.0)


def test_cancel_then_retry_by_filter(planned, capsys):
    assert cli("cancel", "--db", planned, "--filter", "variant=h=16x16") == 0
    assert "3 jobs cancelled" in capsys.readouterr().out
    assert sorted(j.status for j in jobs(planned)) == ["cancelled"] * 3 + ["pending"] * 3
    assert cli("retry", "--db", planned, "--sweep", "t", "--filter", "status=cancelled") == 0
    assert "3 jobs back to pending" in capsys.readouterr().out
    assert all(j.status == "pending" for j in jobs(planned))


@pytest.mark.parametrize("args, message", [
    (["cancel"], "name the jobs with --sweep and/or --filter, or pass --all"),
    (["retry", "--filter", "algorithm=bc"], "unknown key 'algorithm' (did you mean 'algo'?)"),
    (["retry", "--filter", "status=faild"], "unknown job status 'faild' (did you mean 'failed'?)"),
    (["status", "--sweep", "tt"], "no sweep named 'tt'"),
    (["run", "--workers", "0"], "--workers must be at least 1"),
    (["retry", "--filter", "job=abc"], "job ids are integers"),
])
def test_bad_selections_are_one_line_user_errors_and_change_nothing(planned, capsys, args, message):
    before = [(j.id, j.status) for j in jobs(planned)]
    capsys.readouterr()
    assert cli(*args, "--db", planned) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert [(j.id, j.status) for j in jobs(planned)] == before


def test_the_live_display_shows_the_sweep_bar_and_a_line_per_worker(planned):
    import io

    from rich.console import Console

    from ablate.pool import Pool, PoolOptions
    from ablate.progress import LiveDisplay

    with open_store(planned) as store:
        pool = Pool(planned, store, PoolOptions(workers=2), sweep="t")
        pool.slots[0].name, pool.slots[1].name = "host:1:w0.1", "host:1:w1.1"
        job = store.claim("host:1:w0.1", 60)
        store.heartbeat(job.id, "host:1:w0.1", 60, steps_done=200, steps_per_sec=40.0)
        store.write_eval(job.id, 100, 0.0, [12.5, 13.5], None)
        pool.slots[0].process = pool.slots[1].process = object()  # both slots count as started
        pool.slots[1].finished = False
        out = io.StringIO()
        display = LiveDisplay(Console(file=out, force_terminal=True, color_system=None, width=140))
        with display:
            display.update(pool)
    text = out.getvalue()
    assert "0/6 done, 1 running, 5 pending" in text
    assert "bc" in text and "200/300" in text and "40" in text and "13.0" in text and " 2s" in text
    assert "w1" in text and "starting" in text


def _every_status(url: str) -> None:
    """One job of the sweep in each status, the running one making its dataset."""
    with open_store(url) as store:
        for worker, end in (("w-done", "finish"), ("w-fail", "fail"), ("w-div", "diverge"), ("w-prune", "prune"),
                            ("w-run", None)):
            job = store.claim(worker, 60)
            if end == "finish":
                store.finish(job.id, worker)
            elif end == "fail":
                store.fail(job.id, worker, "d4rl:/gone.hdf5: no such file", retry=False)
            elif end == "diverge":
                store.mark_diverged(job.id, worker, 100, "non-finite metrics in steps 0-100")
            elif end == "prune":
                store.mark_pruned(job.id, worker, 100)
            else:
                store.set_activity(job.id, worker, "making dataset gym:hopper/medium: SAC on gym:Hopper-v5 250/1,500")
        store.cancel(JobFilter(job_ids=[store.jobs(JobFilter(status="pending"))[0].id]))


def test_status_at_80_columns_cuts_no_header_and_shows_activities_and_the_first_failure(planned):
    import os
    import subprocess
    import sys

    _every_status(planned)
    done = subprocess.run([sys.executable, "-m", "ablate", "status", "--db", planned], capture_output=True,
                          text=True, env={**os.environ, "COLUMNS": "80"})
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert "…" not in out and "..." not in out
    table = out.split("\n")[:5]
    assert all(len(line) <= 80 for line in table), out
    for short in ("run", "pend", "fail", "div", "prun", "canc"):  # every status occurs: abbreviated, explained
        assert f" {short} " in table[1], out
    assert ("run = running, pend = pending, fail = failed, div = diverged, prun = pruned, canc = cancelled, "
            "st/s = steps/s") in " ".join(out.split())  # the legend, wrapped to the width
    assert "t: w-run: making dataset gym:hopper/medium: SAC on gym:Hopper-v5 250/1,500" in out
    assert "t: 1 failed, 1 diverged; the first, job 2 (h=16x16 · d4rl:" in out and "): d4rl:/gone.hdf5: no such file" in out
    assert f"  retry them: ablate retry --sweep t --db {planned}" in out
    wide = subprocess.run([sys.executable, "-m", "ablate", "status", "--db", planned], capture_output=True,
                          text=True, env={**os.environ, "COLUMNS": "160"}).stdout
    assert all(name in wide for name in ("running", "pending", "diverged", "cancelled")) and " = " not in wide


def test_status_json_names_the_first_failure_and_the_retry_command(planned, capsys):
    _every_status(planned)
    capsys.readouterr()
    assert cli("status", "--db", planned, "--json") == 0
    [row] = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert row["first_failure"]["status"] == "failed" and row["first_failure"]["error"].endswith("no such file")
    assert row["retry"] == f"ablate retry --sweep t --db {planned}"
    assert row["activities"] == ["w-run: making dataset gym:hopper/medium: SAC on gym:Hopper-v5 250/1,500"]


def test_the_live_and_plain_displays_show_a_worker_making_its_dataset(planned):
    import io

    from rich.console import Console

    from ablate.pool import Pool, PoolOptions
    from ablate.progress import LiveDisplay, PlainDisplay

    making = "making dataset gym:hopper/medium: roll out medium 120/300"
    with open_store(planned) as store:
        pool = Pool(planned, store, PoolOptions(workers=1), sweep="t")
        pool.slots[0].name = "host:1:w0.1"
        job = store.claim("host:1:w0.1", 60)
        store.set_activity(job.id, "host:1:w0.1", making)
        pool.slots[0].process = object()
        out = io.StringIO()
        with LiveDisplay(Console(file=out, force_terminal=True, color_system=None, width=80)) as display:
            display.update(pool)
        lines = io.StringIO()
        PlainDisplay(stream=lines).update(pool, force=True)
    assert " ".join(out.getvalue().split()).count("making dataset gym:hopper/medium: roll out medium 120/300") == 1
    assert "…" not in out.getvalue()
    assert "w0 bc · d4rl:" in lines.getvalue() and making in lines.getvalue()


def test_status_says_which_device_each_sweeps_running_jobs_train_on(planned, capsys):
    from tests.db.store_workers import pack_key

    with open_store(planned) as store:
        store.claim("w-cpu", 60, device="cpu")
        store.claim_pack("w-gpu", 60, 4, lambda config: "same", device="gpu 1: NVIDIA H100")
        store.claim_pack("w-gpu2", 60, 4, pack_key, device="gpu 1: NVIDIA H100")  # no key: alone
    capsys.readouterr()
    assert cli("status", "--db", planned) == 0
    out = capsys.readouterr().out
    assert "t: on cpu: 1 job on 1 worker\n" in out
    assert "t: on gpu 1: NVIDIA H100: 5 jobs on 2 workers (packs of up to 4)\n" in out
    assert cli("status", "--db", planned, "--json") == 0
    [row] = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert row["devices"] == ["cpu: 1 job on 1 worker", "gpu 1: NVIDIA H100: 5 jobs on 2 workers (packs of up to 4)"]

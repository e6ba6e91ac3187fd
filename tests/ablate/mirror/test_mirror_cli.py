"""`--mirror` values checked when `ablate run` / `ablate worker` start: one line, exit 2, nothing written."""

from __future__ import annotations

import pytest

from ablate.mirror import spec
from ablate.mirror.spec import mirror_arguments, parse_mirrors
from tests.ablate.cli.exits import assert_refused
from tests.ablate.run.helpers import jobs, plan, write_sweep


@pytest.fixture
def planned(tmp_path, home, hopper_file, capsys):
    url = f"sqlite:///{tmp_path / 'a.db'}"
    plan(write_sweep(tmp_path, hopper_file), url)
    capsys.readouterr()
    return url


@pytest.mark.parametrize("command", ["run", "worker"])
@pytest.mark.parametrize("value, message", [
    ("tensorbord", "--mirror 'tensorbord': not a mirror (did you mean 'tensorboard'?); use tensorboard[:DIR] or "
                   "wandb[:PROJECT]"),
    ("wandbb:proj", "--mirror 'wandbb:proj': not a mirror (did you mean 'wandb'?); use tensorboard[:DIR] or "
                    "wandb[:PROJECT]"),
    ("mlflow", "--mirror 'mlflow': not a mirror; use tensorboard[:DIR] or wandb[:PROJECT]"),
    ("wandb:a/b", "--mirror 'wandb:a/b': a W&B project name cannot contain / \\ # ? % or :"),
])
def test_a_bad_mirror_exits_2_with_one_line_and_a_did_you_mean(command, value, message, planned, tmp_path, capsys):
    assert_refused([command, "--db", planned, "--mirror", value], message, capsys, tmp_path, "a.db*")
    assert [job.status for job in jobs(planned)] == ["pending"]


def test_a_mirror_folder_that_is_a_file_and_a_mirror_given_twice_are_refused(planned, tmp_path, capsys):
    (tmp_path / "runs").write_text("")
    assert_refused(["run", "--db", planned, "--mirror", f"tensorboard:{tmp_path / 'runs'}"],
                   f"--mirror 'tensorboard:{tmp_path / 'runs'}': {tmp_path / 'runs'} is a file, not a folder",
                   capsys, tmp_path, "a.db*")
    assert_refused(["run", "--db", planned, "--mirror", "wandb", "--mirror", "wandb:other"],
                   "--mirror wandb is given 2 times; give each mirror once", capsys, tmp_path, "a.db*")


@pytest.mark.parametrize("kind, extra", [("tensorboard", "tensorboard"), ("wandb", "wandb")])
def test_a_mirror_whose_extra_is_not_installed_exits_2_at_start_with_the_pip_command(kind, extra, planned, tmp_path,
                                                                                     capsys, monkeypatch):
    missing = f"{kind}_not_installed_here"  # a module no environment has: find_spec finds nothing, as without the extra
    monkeypatch.setitem(spec.NEEDS, kind, (missing, extra))
    assert_refused(["run", "--db", planned, "--mirror", kind],
                   f"--mirror {kind}: {missing} is not installed; install it with pip install 'ablate[{extra}]'",
                   capsys, tmp_path, "a.db*")
    assert [job.status for job in jobs(planned)] == ["pending"]


def test_a_workers_command_line_gives_the_same_mirrors_with_absolute_folders(tmp_path, monkeypatch):
    pytest.importorskip("tensorboardX")
    pytest.importorskip("wandb")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("WANDB_PROJECT", raising=False)
    specs = parse_mirrors(["tensorboard", " WandB "])
    assert mirror_arguments(specs) == ["--mirror", f"tensorboard:{tmp_path / 'runs'}", "--mirror", "wandb:ablate"]
    assert parse_mirrors(mirror_arguments(specs)[1::2]) == specs
    monkeypatch.setenv("WANDB_PROJECT", "lab")
    assert parse_mirrors(["wandb"])[0].target == "lab"


def test_submit_passes_the_mirrors_to_its_tasks_workers_and_refuses_a_bad_one(planned, tmp_path, capsys):
    pytest.importorskip("tensorboardX")
    from ablate.cli import main
    from ablate.cluster import submit as cluster

    runs = tmp_path / "shared-runs"
    with pytest.raises(SystemExit) as done:
        main(["submit", "--local", "1", "--dry-run", "--db", planned, "--mirror", f"tensorboard:{runs}"])
    out = capsys.readouterr().out
    assert done.value.code == 0 and f"each worker mirrors its evaluations to tensorboard {runs}" in out
    request = cluster.SubmitRequest(cluster="local", workers=1, db_url=planned, mirrors=(f"tensorboard:{runs}",))
    assert cluster.plan(request, dry_run=True).task.mirrors == [f"tensorboard:{runs}"]
    assert_refused(["submit", "--local", "1", "--db", planned, "--mirror", "tensorbaord"],
                   "--mirror 'tensorbaord': not a mirror (did you mean 'tensorboard'?); use tensorboard[:DIR] or "
                   "wandb[:PROJECT]", capsys, tmp_path, "a.db*")


def test_tune_checks_its_mirrors_and_refuses_one_for_workers_it_does_not_start(planned, hopper_file, tmp_path, capsys):
    from tests.ablate.tune.test_tune_run import write_tune

    tune_file = write_tune(tmp_path, hopper_file)
    assert_refused(["tune", str(tune_file), "--db", planned, "--mirror", "tensorbord"],
                   "--mirror 'tensorbord': not a mirror (did you mean 'tensorboard'?); use tensorboard[:DIR] or "
                   "wandb[:PROJECT]", capsys, tmp_path, "a.db*")
    assert_refused(["tune", str(tune_file), "--db", planned, "--workers", "0", "--pending", "2", "--mirror", "wandb"],
                   "--mirror is for the workers this command starts: with --workers 0, give --mirror to the workers "
                   "elsewhere (ablate submit --mirror, ablate worker --mirror)", capsys, tmp_path, "a.db*")
    assert_refused(["tune", str(tune_file), "--db", planned, "--best", "--mirror", "wandb"],
                   "--mirror is for the workers this command starts: --best trains nothing", capsys, tmp_path, "a.db*")
    assert not list(tmp_path.glob("a.db.optuna*"))

"""What a project folder holds does not leak into ablate: its database is its own, its packages its own."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from db.engine import identity
from tests.ablate.run.helpers import eval_steps, finish, jobs, plan, write_sweep

ABLATE = str(Path(sys.executable).with_name("ablate"))  # the installed command, as a user types it


def test_the_database_identity_is_the_file_or_the_server_not_the_url_text(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert identity("sqlite:///ablate.db") == identity(f"sqlite:///{tmp_path}/ablate.db")
    assert identity("sqlite:///ablate.db") == identity(f"sqlite:///{tmp_path}/sub/../ablate.db")
    (tmp_path / "other").mkdir()
    monkeypatch.chdir(tmp_path / "other")
    assert identity("sqlite:///ablate.db") != identity(f"sqlite:///{tmp_path}/ablate.db")
    assert identity("postgresql://a@db.lab:5432/ablate") == identity("postgresql+psycopg://b:secret@db.lab/ablate")
    assert identity("postgresql://a@db.lab/ablate") != identity("postgresql://a@db.lab/other")


@pytest.mark.slow
def test_two_projects_with_the_same_relative_database_and_shadowing_folders_run_at_once(tmp_path, home,
                                                                                         hopper_file):
    """Each project folder plans into its own `sqlite:///ablate.db` (the same URL text, the same job ids and
    hashes) and holds folders named db/ and agents/ that would break an import of ablate's own packages."""
    projects = []
    for name in ("one", "two"):
        folder = tmp_path / name
        for shadow in ("db", "agents", "ablate"):
            (folder / shadow).mkdir(parents=True)
            (folder / shadow / "__init__.py").write_text("raise ImportError('a user folder, not ablate')\n")
        plan(write_sweep(folder, hopper_file, seeds=2, steps=300), f"sqlite:///{folder / 'ablate.db'}")
        projects.append(folder)
    runs = [subprocess.Popen([ABLATE, "run", "--workers", "1", "--db", "sqlite:///ablate.db"], cwd=folder,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for folder in projects]
    for process in runs:
        code, output = finish(process, timeout=300)
        assert code == 0, output
    for folder in projects:
        url = f"sqlite:///{folder / 'ablate.db'}"
        finished = jobs(url)
        assert [job.status for job in finished] == ["done", "done"], [job.error for job in finished]
        assert all(eval_steps(url, job.id) == [100, 200, 300] for job in finished)
    assert len(list((home / "checkpoints").iterdir())) == 2  # one folder of checkpoints per database

"""The bad-input corpus: every command's refusals in one table that grows with each case found.

Each case runs the real CLI entry point against a database holding one planned sweep and checks the promise
of the README: exit code 2, one line on stderr naming the field, nothing on stdout, and the database's files
byte for byte as they were (sha256). Sweep-file refusals of `ablate plan` have their own, larger corpus in
tests/ablate/plan/test_plan_errors.py.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from tests.ablate.cli.exits import exit_code

SWEEP = """\
name: t
algo: crr
baseline: crr_plus
ablations:
  - double_q: false
datasets: [dmc:cartpole-swingup/medium-replay]
seeds: 2
train: {steps: 1000, eval_every: 500, eval_episodes: 2, running_window: 2}
"""

# name: (argv, words the one line must hold); "{db}" is the database's URL, "{tmp}" the test's folder
CASES = {
    "plan into a read-only database": (
        ["plan", "{tmp}/more.yaml", "--db", "sqlite:///file:{tmp}/ablate.db?mode=ro&uri=true"],
        ["is read-only here", "copy it somewhere writable"]),
    "an unknown SQLite URL parameter": (["status", "--db", "sqlite:///{tmp}/ablate.db?foo=bar"],
                                        ["unknown query parameter 'foo' for SQLite", "uri=true"]),
    "an unknown PostgreSQL URL parameter": (["status", "--db", "postgresql://u@127.0.0.1:1/x?foo=bar"],
                                            ['invalid connection option "foo"']),
    "run with a lease of 0": (["run", "--db", "{db}", "--lease", "0"], ["--lease must be from 2 to 604800 seconds"]),
    "run with a negative lease": (["run", "--db", "{db}", "--lease", "-5"], ["--lease must be from 2"]),
    "run with an endless lease": (["run", "--db", "{db}", "--lease", "1e30"], ["--lease must be from 2"]),
    "run recycling after -1 jobs": (["run", "--db", "{db}", "--recycle-after", "-1"],
                                    ["--recycle-after must be at least 1, not -1"]),
    "run recycling after 0 jobs": (["run", "--db", "{db}", "--recycle-after", "0"],
                                   ["--recycle-after must be at least 1, not 0"]),
    "worker on a core that does not exist": (["worker", "--db", "{db}", "--cpu", "99"],
                                             ["--cpu 99: this process may run on cores"]),
    "worker on a negative core": (["worker", "--db", "{db}", "--cpu", "-1"], ["--cpu -1: this process may run"]),
    "worker recycling after -1 jobs": (["worker", "--db", "{db}", "--recycle-after", "-1"],
                                       ["--recycle-after must be at least 0 (0: never), not -1"]),
    "worker with a lease of 1 s": (["worker", "--db", "{db}", "--lease", "1"], ["--lease must be from 2"]),
    "export to a virtual file system": (["export", "--db", "{db}", "--out", "/proc/ablate-export.csv"],
                                        ["--out: cannot write /proc/ablate-export.csv"]),
    "export to a folder": (["export", "--db", "{db}", "--out", "{tmp}"], ["is a folder; name a file"]),
    "export to a missing folder": (["export", "--db", "{db}", "--out", "{tmp}/no/x.csv"], ["does not exist"]),
    "report window longer than the runs": (
        ["report", "--db", "{db}", "--window", "100", "--allow-partial"],
        ["--window 100: the runs of sweep 't' have 2 evaluations", "choose L from 1 to 2"]),
    "report of a study that is not there": (["report", "--db", "{db}", "--study", "nope"],
                                            ["--study: no study named 'nope'", "run `ablate tune FILE`"]),
    "report of a study and a sweep at once": (["report", "--db", "{db}", "--study", "nope", "--sweep", "t"],
                                              ["--study reports a tuning study on its own; drop --sweep"]),
}


def digest(folder: Path) -> dict[str, str]:
    """The database's content: its file and its write-ahead log (a missing log is an empty one). The -shm
    file is SQLite's shared-memory index of the log, which even a read-only connection may create."""
    files = [folder / "ablate.db", folder / "ablate.db-wal"]
    return {p.name: hashlib.sha256(p.read_bytes() if p.exists() else b"").hexdigest() for p in files}


@pytest.fixture
def planned(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ABLATE_HOME", str(tmp_path / "home"))
    (tmp_path / "t.yaml").write_text(SWEEP)
    (tmp_path / "more.yaml").write_text(SWEEP.replace("seeds: 2", "seeds: 3"))
    url = f"sqlite:///{tmp_path / 'ablate.db'}"
    assert exit_code(["plan", str(tmp_path / "t.yaml"), "--db", url]) == 0
    capsys.readouterr()
    return tmp_path, url


@pytest.mark.parametrize("kind", list(CASES))
def test_bad_input_exits_2_with_one_line_and_leaves_the_database_unchanged(kind, planned, capsys):
    folder, url = planned
    argv, words = CASES[kind]
    before = digest(folder)
    assert exit_code([part.replace("{db}", url).replace("{tmp}", str(folder)) for part in argv]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for word in words:
        assert word in err
    assert digest(folder) == before

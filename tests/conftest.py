"""Shared fixtures: real databases.

- `sqlite_url`: a fresh SQLite file under the test's tmp_path.
- `postgres_server` (session): a real PostgreSQL server, initdb'd into a temp folder as the `postgres` user
  (when running as root), on a free local port with its socket in that folder; stopped and deleted at the
  end. It never skips: if the server cannot start, the test fails saying why.
- `pg_url`: a fresh, empty database on that server for one test (postgresql+psycopg://...).
- `db_url`: parametrised over both engines; use it for tests that must hold on SQLite and PostgreSQL.
"""

from __future__ import annotations

import glob
import itertools
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

# tests/db, tests/ablate and tests/agents have no __init__.py, and pytest puts tests/ on sys.path: without
# the repository root there too, `import db` would find the namespace folder tests/db (the editable install's
# finder comes after the path scan). A regular package anywhere on sys.path wins over namespace folders.
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))

# One persistent XLA compilation cache for every test and every process a test starts (workers inherit the
# environment, and ablate.worker only sets its own cache folder when none is set): the same tiny programs
# compile once per machine instead of once per test. Set before anything imports JAX, which reads it then.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                      str(Path(tempfile.gettempdir()) / f"ablate-tests-jax-cache-{os.getuid()}"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

# pytest-xdist's workers (`make test` runs two) inherit COLUMNS=80 and LINES=24 from execnet; a test of what a
# command prints expects the environment of a plain run, where neither is set unless the user set it.
if os.environ.get("PYTEST_XDIST_WORKER"):
    for name in ("COLUMNS", "LINES"):
        if os.environ.get(name) == {"COLUMNS": "80", "LINES": "24"}[name]:
            del os.environ[name]


@dataclass(frozen=True)
class PostgresServer:
    host: str
    port: int
    user: str

    def url(self, database: str = "postgres") -> str:
        return f"postgresql+psycopg://{self.user}@{self.host}:{self.port}/{database}"

    def create_database(self, name: str) -> str:
        import psycopg

        with psycopg.connect(
            host=self.host, port=self.port, user=self.user, dbname="postgres", autocommit=True
        ) as connection:
            connection.execute(f'CREATE DATABASE "{name}"')
        return self.url(name)


def _server_binaries() -> tuple[Path, Path]:
    found = shutil.which("initdb")
    candidates = [found] if found else []
    candidates += sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), reverse=True)
    for initdb in candidates:
        real = Path(initdb).resolve()
        if (real.parent / "pg_ctl").exists():
            return real, real.parent / "pg_ctl"
    pytest.fail(
        "PostgreSQL server binaries (initdb, pg_ctl) not found on PATH or under "
        "/usr/lib/postgresql/*/bin: install them (Debian: apt-get install postgresql)",
        pytrace=False,
    )


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _as_server_user(command: list) -> list[str]:
    command = [str(part) for part in command]
    if os.geteuid() != 0:
        return command  # a normal user runs their own server
    runner = shutil.which("runuser")
    return (
        [runner, "-u", "postgres", "--", *command] if runner else ["su", "postgres", "-c", " ".join(command)]
    )


def _run(command: list, what: str, log: Path | None = None) -> None:
    done = subprocess.run(_as_server_user(command), capture_output=True, text=True, timeout=120)
    if done.returncode != 0:
        details = (done.stderr or done.stdout).strip()
        if log is not None and log.exists():
            details += "\n--- server log ---\n" + log.read_text()[-3000:]
        pytest.fail(
            f"PostgreSQL test server: {what} failed (exit {done.returncode}):\n{details}", pytrace=False
        )


@pytest.fixture(scope="session")
def postgres_server():
    initdb, pg_ctl = _server_binaries()
    root = Path(tempfile.mkdtemp(prefix="ablate-pg-"))
    data, log = root / "data", root / "server.log"
    if os.geteuid() == 0:
        shutil.chown(root, "postgres", "postgres")
    _run(
        [initdb, "-D", data, "-U", "postgres", "-A", "trust", "-E", "UTF8", "--no-sync", "--no-instructions"],
        "initdb",
    )
    port = None
    for _ in range(3):  # a free port can be taken between probing and binding
        port = _free_port()
        options = (
            f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off "
            "-c synchronous_commit=off -c full_page_writes=off -c max_connections=100"
        )
        done = subprocess.run(
            _as_server_user([pg_ctl, "-D", data, "-l", log, "-o", options, "-w", "-t", "60", "start"]),
            capture_output=True,
            text=True,
            timeout=90,
        )
        if done.returncode == 0:
            break
        time.sleep(0.2)
    else:
        tail = log.read_text()[-3000:] if log.exists() else ""
        pytest.fail(
            f"PostgreSQL test server did not start:\n{done.stderr or done.stdout}\n{tail}", pytrace=False
        )
    try:
        yield PostgresServer("127.0.0.1", port, "postgres")
    finally:
        subprocess.run(
            _as_server_user([pg_ctl, "-D", data, "-m", "immediate", "-w", "stop"]),
            capture_output=True,
            timeout=60,
        )
        shutil.rmtree(root, ignore_errors=True)


_database_numbers = itertools.count()


@pytest.fixture
def pg_url(postgres_server) -> str:
    return postgres_server.create_database(f"test_{os.getpid()}_{next(_database_numbers)}")


@pytest.fixture
def sqlite_url(tmp_path) -> str:
    return f"sqlite:///{tmp_path / 'ablate.db'}"


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request) -> str:
    return request.getfixturevalue("sqlite_url" if request.param == "sqlite" else "pg_url")

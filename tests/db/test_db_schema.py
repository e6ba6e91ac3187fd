"""Schema revisions: new databases at head, older ones refused until upgraded, newer ones refused unchanged."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import create_engine, inspect, text
from sqlalchemy.engine import make_url

from db import SchemaError, StoreError, migrate, open_store
from db.schema import TABLES, metadata

ROOT = Path(__file__).resolve().parents[2]


def ablate(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ablate", *args], capture_output=True, text=True, cwd=ROOT, timeout=120
    )


def file_of(url: str) -> Path:
    return Path(make_url(url).database)


def stamp(url: str, revision: str) -> None:
    """Write a revision into the version table directly, as another ablate version would have."""
    engine = create_engine(url)
    with engine.begin() as connection:
        connection.execute(text(f"UPDATE {migrate.VERSION_TABLE} SET version_num = :rev"), {"rev": revision})
    engine.dispose()


def index_names(url: str) -> set[str]:
    engine = create_engine(url)
    with engine.connect() as connection:
        names = {
            index["name"]
            for table in TABLES
            for index in inspect(connection).get_indexes(table)
            if index["name"].startswith("ix_")
        }  # PostgreSQL lists unique constraints' indexes too
    engine.dispose()
    return names


def test_a_new_database_is_created_at_head_with_every_table(db_url):
    with open_store(db_url) as store:
        tables = set(inspect(store.engine).get_table_names())
        assert set(TABLES) | {migrate.VERSION_TABLE} <= tables
        if store.engine.dialect.name == "sqlite":
            with store.engine.connect() as connection:
                assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
                assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    state = migrate.current(db_url)
    assert state.current == migrate.head_revision() == migrate.scripts().get_current_head()
    assert state.up_to_date
    assert {"ix_jobs_status_id", "ix_jobs_status_lease_expires_at"} <= index_names(db_url)


def test_the_head_constant_is_the_newest_script_and_opening_needs_no_alembic(sqlite_url):
    assert migrate.HEAD == migrate.scripts().get_current_head()
    open_store(sqlite_url).close()
    probe = "import sys; from db import open_store; open_store(sys.argv[1]).close(); print('alembic' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", probe, sqlite_url], capture_output=True, text=True, cwd=ROOT)
    assert done.stdout.strip() == "False", done.stderr


def test_the_migrations_build_exactly_the_schema_the_code_declares(db_url):
    open_store(db_url).close()
    engine = create_engine(db_url)
    with engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        differences = [d for d in compare_metadata(context, metadata) if "alembic_version" not in str(d)]
    engine.dispose()
    assert differences == []


def test_a_database_from_a_newer_ablate_is_refused_and_its_file_left_byte_for_byte(sqlite_url):
    open_store(sqlite_url).close()
    stamp(sqlite_url, "0099")
    before = file_of(sqlite_url).read_bytes()
    with pytest.raises(SchemaError) as refused:
        open_store(sqlite_url)
    message = str(refused.value)
    assert "0099" in message and migrate.HEAD in message and "newer" in message
    assert "\n" not in message
    assert SchemaError.is_user_error is True
    assert file_of(sqlite_url).read_bytes() == before

    done = ablate("db", "upgrade", "--db", sqlite_url)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("error: ") and "0099" in done.stderr
    assert "Traceback" not in done.stderr
    assert file_of(sqlite_url).read_bytes() == before
    assert "newer" in ablate("db", "current", "--db", sqlite_url).stdout
    assert file_of(sqlite_url).read_bytes() == before


def test_a_newer_postgresql_database_is_refused_and_keeps_its_revision(pg_url):
    open_store(pg_url).close()
    stamp(pg_url, "0099")
    with pytest.raises(SchemaError, match=f"0099.*newer.*{migrate.HEAD}"):
        open_store(pg_url)
    with pytest.raises(SchemaError, match="0099"):
        migrate.upgrade(pg_url)
    assert migrate.current(pg_url).current == "0099"


@pytest.mark.slow
def test_an_older_database_is_refused_with_the_upgrade_hint_until_ablate_db_upgrade(db_url):
    migrate.upgrade(db_url, "0001")
    assert migrate.current(db_url).current == "0001"
    sqlite_bytes = file_of(db_url).read_bytes() if db_url.startswith("sqlite") else None
    with pytest.raises(SchemaError) as refused:
        open_store(db_url)
    if sqlite_bytes is not None:
        assert file_of(db_url).read_bytes() == sqlite_bytes
    assert "`ablate db upgrade --db" in str(refused.value) and "0001" in str(refused.value)
    assert "ix_jobs_status_id" not in index_names(db_url)

    done = ablate("db", "upgrade", "--db", db_url)
    assert done.returncode == 0, done.stderr
    assert f"from schema revision 0001 to {migrate.HEAD}" in done.stdout
    with open_store(db_url) as store:
        assert store.counts()["pending"] == 0
    assert "ix_jobs_status_id" in index_names(db_url)
    assert "up to date" in ablate("db", "current", "--db", db_url).stdout
    assert f"already at schema revision {migrate.HEAD}" in ablate("db", "upgrade", "--db", db_url).stdout


def test_a_failing_upgrade_leaves_the_database_at_its_old_revision(db_url):
    migrate.upgrade(db_url, "0001")
    engine = create_engine(db_url)
    with engine.begin() as connection:  # 0002's third index name, taken: 0002 fails after two indexes
        connection.execute(text("CREATE INDEX ix_jobs_algo_dataset ON jobs (seed)"))
    engine.dispose()
    with pytest.raises(Exception, match="ix_jobs_algo_dataset"):
        migrate.upgrade(db_url)
    assert migrate.current(db_url).current == "0001"
    assert index_names(db_url) == {"ix_jobs_algo_dataset"}  # the two it made were rolled back


def test_a_database_with_our_tables_but_no_revision_is_refused(sqlite_url):
    with sqlite3.connect(file_of(sqlite_url)) as connection:
        connection.execute("CREATE TABLE jobs (id INTEGER PRIMARY KEY)")
    connection.close()
    before = file_of(sqlite_url).read_bytes()
    with pytest.raises(SchemaError, match="not made by ablate"):
        open_store(sqlite_url)
    with pytest.raises(SchemaError, match="not made by ablate"):
        migrate.upgrade(sqlite_url)
    assert file_of(sqlite_url).read_bytes() == before


def test_ablate_shares_a_database_with_other_tables_such_as_optunas(pg_url):
    engine = create_engine(pg_url)
    with engine.begin() as connection:
        connection.execute(text("CREATE TABLE studies (study_id INTEGER PRIMARY KEY)"))
        connection.execute(text("CREATE TABLE alembic_version (version_num VARCHAR(32) PRIMARY KEY)"))
        connection.execute(text("INSERT INTO alembic_version VALUES ('v3.2.0.a')"))
    engine.dispose()
    with open_store(pg_url) as store:
        assert store.counts()["pending"] == 0
    assert migrate.current(pg_url).up_to_date


def test_ablate_db_current_creates_nothing(tmp_path):
    url = f"sqlite:///{tmp_path / 'absent.db'}"
    done = ablate("db", "current", "--db", url)
    assert done.returncode == 0
    assert "no ablate schema yet" in done.stdout
    assert not (tmp_path / "absent.db").exists()


@pytest.mark.parametrize(
    "url, words",
    [
        ("mysql://localhost/x", "unsupported backend 'mysql'"),
        ("not a url", "is not a URL"),
        ("sqlite:////no/such/folder/x.db", "folder '/no/such/folder' does not exist"),
    ],
)
def test_unusable_urls_are_one_line_user_errors(url, words):
    with pytest.raises(StoreError, match=words):
        open_store(url)
    done = ablate("db", "upgrade", "--db", url)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [done.stderr.strip()]
    assert words in done.stderr


def test_a_file_that_is_not_sqlite_is_a_user_error(tmp_path):
    path = tmp_path / "notes.db"
    path.write_text("these are not the tables you are looking for\n" * 100)
    with pytest.raises(StoreError, match="cannot read database"):
        open_store(f"sqlite:///{path}")
    assert path.read_text().startswith("these are not")


def test_a_postgresql_server_that_is_not_there_is_a_user_error(postgres_server):
    url = f"postgresql://postgres:secret@127.0.0.1:{postgres_server.port}/no_such_database"
    with pytest.raises(StoreError) as refused:
        open_store(url)
    assert "cannot read database" in str(refused.value) and "secret" not in str(refused.value)


def test_the_0004_upgrade_stores_each_sweeps_report_settings_from_its_file(db_url):
    """A database at revision 0003 with sweeps in it (a baseline by preset, one by label, a benchmark, one that
    leaves the train settings to their defaults) comes out of the upgrade with what reports need."""
    from datetime import UTC, datetime

    from sqlalchemy import insert, select

    from db.engine import make_engine
    from db.schema import sweeps

    migrate.upgrade(db_url, "0003")
    files = {
        "by-preset": "name: by-preset\nalgo: crr\nbaseline: crr_plus\ndatasets: [x]\nseeds: 1\n"
                     "train: {steps: 1_000, eval_every: 500, running_window: 2}\n",
        "by-label": "name: by-label\nalgo: iql\nbaseline: {preset: iql, label: mine, policy_lr: 1e-4}\n"
                    "datasets: [x]\nseeds: 1\ntrain: {running_window: 3}\n",
        "benchmark": "name: benchmark\nalgo: [bc, iql]\ndatasets: [x]\nseeds: 1\n",
        "algo-only": "name: algo-only\nalgo: td3_bc\ndatasets: [x]\nseeds: 1\n",
    }
    engine = make_engine(db_url)
    with engine.begin() as connection:
        for name, spec in files.items():
            connection.execute(insert(sweeps).values(name=name, spec=spec, created_at=datetime.now(UTC)))
    engine.dispose()
    migrate.upgrade(db_url)
    with open_store(db_url) as store, store.engine.connect() as connection:
        rows = connection.execute(select(sweeps.c.name, sweeps.c.baseline, sweeps.c.running_window,
                                         sweeps.c.eval_every).order_by(sweeps.c.id)).all()
    assert [tuple(row) for row in rows] == [("by-preset", "crr_plus", 2, 500), ("by-label", "mine", 3, 10_000),
                                            ("benchmark", None, 10, 10_000), ("algo-only", "td3_bc", 10, 10_000)]

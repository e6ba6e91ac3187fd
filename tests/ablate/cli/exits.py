"""The CLI run in-process as a shell would run it: its exit status, and the check that a refusal is one line
on stderr and leaves every file it could have written as it was."""

from pathlib import Path

import pytest

from ablate.cli import main


def exit_code(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as done:
        main(argv)
    return done.value.code


def snapshot(folder: Path, pattern: str) -> dict[str, bytes]:
    """The bytes of every file in folder matching pattern (the database and anything beside it)."""
    return {path.name: path.read_bytes() for path in sorted(folder.glob(pattern))}


def assert_refused(argv: list[str], message: str, capsys, folder: Path, pattern: str) -> None:
    """argv exits 2 with exactly `error: message` on stderr, nothing on stdout, and the files unchanged."""
    before = snapshot(folder, pattern)
    assert exit_code(argv) == 2
    out, err = capsys.readouterr()
    assert err == f"error: {message}\n"
    assert out == ""
    assert snapshot(folder, pattern) == before

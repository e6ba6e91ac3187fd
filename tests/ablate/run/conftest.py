"""Fixtures of the run tests that more than one module uses."""

from __future__ import annotations

import subprocess

import pytest


@pytest.fixture
def full_checkpoint_disk(home):
    """$ABLATE_HOME/checkpoints on a 1 MiB tmpfs, already full; the rest of the home on the normal disk."""
    mount = home / "checkpoints"
    mount.mkdir(parents=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)], capture_output=True,
                          text=True)
    if done.returncode != 0:
        pytest.fail(f"cannot mount a tmpfs for the full-disk test: {done.stderr.strip()}")
    try:
        with open(mount / "filler", "wb") as handle:
            try:
                while True:
                    handle.write(b"\0" * 65536)
                    handle.flush()
            except OSError:
                pass
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)

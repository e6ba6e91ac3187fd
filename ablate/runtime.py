"""The memory allocator of the processes that train, chosen in one place before anything imports JAX.

XLA's CPU runtime allocates the temporaries of each call of a compiled program as one block. A CQL update
(its critics see 1 + 3 x 10 actions per state) needs tens of MB of them; glibc's malloc maps a block above
its 32 MB ceiling with mmap and unmaps it again on free (in most processes: it varies from run to run), so
each update faults in thousands of fresh pages. tcmalloc keeps freed memory for the next call (the figures:
docs/PERFORMANCE.md, "Memory allocator"). A process cannot change its allocator once it runs, so the
commands that train re-execute themselves once with it in LD_PRELOAD.

ABLATE_ALLOCATOR: tcmalloc | jemalloc | system; unset, tcmalloc or else jemalloc when installed.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from ablate import settings

VARIABLE = "ABLATE_ALLOCATOR"
CHOICES = ("tcmalloc", "jemalloc", "system")
# the commands whose processes run JAX programs (or start processes that do), as leading words of argv
TRAINING_COMMANDS = (("run",), ("worker",), ("bench",), ("data", "make"))
_LIBRARIES = {"tcmalloc": ("libtcmalloc_minimal.so.4", "libtcmalloc.so.4"), "jemalloc": ("libjemalloc.so.2",)}
_FIND_NAMES = {"tcmalloc": ("tcmalloc_minimal", "tcmalloc"), "jemalloc": ("jemalloc",)}
_PACKAGES = {"tcmalloc": "libtcmalloc-minimal4", "jemalloc": "libjemalloc2"}
_LIBRARY_DIRS = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib",
                 "/usr/local/lib")
_REEXECUTED = "_ABLATE_ALLOCATOR_REEXECUTED"  # set in the re-executed process: it never loops


class AllocatorError(ValueError):
    """ABLATE_ALLOCATOR names an unknown allocator, or one that is not installed."""

    is_user_error = True


def library(name: str) -> str | None:
    """The shared library of allocator `name` (a path, or a soname the loader finds), or None."""
    for directory in _LIBRARY_DIRS:
        for filename in _LIBRARIES.get(name, ()):
            if (Path(directory) / filename).is_file():
                return str(Path(directory) / filename)
    for short in _FIND_NAMES.get(name, ()):
        found = ctypes.util.find_library(short)
        if found:
            return found
    return None


def choose(environ: Mapping[str, str] = os.environ) -> tuple[str, str | None]:
    """(allocator, its library) for this machine and $ABLATE_ALLOCATOR; ('system', None) for glibc's."""
    wanted = environ.get(VARIABLE, "").strip().lower()
    if wanted and wanted not in CHOICES:
        raise AllocatorError(f"{VARIABLE}={environ[VARIABLE]!r}: expected one of {', '.join(CHOICES)}")
    if wanted == "system":
        return "system", None
    for name in (wanted,) if wanted else ("tcmalloc", "jemalloc"):
        found = library(name)
        if found:
            return name, found
    if wanted:
        raise AllocatorError(f"{VARIABLE}={wanted}: its library is not installed "
                             f"(apt install {_PACKAGES[wanted]}, or set {VARIABLE}=system)")
    return "system", None


def loaded(maps: str = "/proc/self/maps") -> str:
    """The allocator this process runs with: 'tcmalloc', 'jemalloc' or 'system'."""
    try:
        text = Path(maps).read_text()
    except OSError:
        return "system"
    for name in ("tcmalloc", "jemalloc"):
        if f"lib{name}" in text:
            return name
    return "system"


def preload_environment(environ: Mapping[str, str], library_path: str) -> dict[str, str]:
    """`environ` with `library_path` first in LD_PRELOAD (kept once)."""
    others = [item for item in environ.get("LD_PRELOAD", "").replace(" ", ":").split(":")
              if item and item != library_path]
    return {**environ, "LD_PRELOAD": ":".join([library_path, *others])}


def trains(argv: Sequence[str]) -> bool:
    """Whether the command line `argv` (without the program name) is one of TRAINING_COMMANDS."""
    return any(tuple(argv[:len(command)]) == command for command in TRAINING_COMMANDS)


def reexecute_with_allocator(argv: Sequence[str]) -> None:
    """Replace this process by `python -m ablate argv` with the chosen allocator preloaded, unless it
    already runs with it (or was re-executed once). The PID stays the same, so a pool or a scheduler that
    started it sees nothing. Call first thing, before JAX starts threads."""
    if not sys.platform.startswith("linux") or os.environ.get(_REEXECUTED):
        return
    name, library_path = choose()
    if library_path is None or loaded() == name:
        return
    environ = preload_environment(os.environ, library_path)
    environ[_REEXECUTED] = "1"
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, settings.ablate_command(*argv), environ)

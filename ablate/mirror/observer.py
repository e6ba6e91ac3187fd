"""The observer a worker hands its trainer: it hears of each evaluation row as it is written and of each job
as it is settled, and copies them to its sinks (TensorBoard, W&B).

The database stays the source of truth. A sink that fails in any way (its package missing on this machine,
a full disk, an exception inside the tracker) is logged once, in one line, and switched off for the rest of
this worker; the job and the worker go on, and every result is in the database as always.

No point is mirrored twice: each run keeps a ledger of the last step it mirrored (written after the tracker
has the point), and a step at or before it is skipped, so a job resumed from a checkpoint (by this worker or
another), or a chunk replayed after a crash between its row and its checkpoint, adds only later points. A
kill between a point's write and its ledger's can repeat that one point.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ablate.errors import one_line
from ablate.mirror.names import RunInfo, run_info


class Sink(Protocol):
    """One tracker: opens a run per job, logs scalars at a step, closes the run."""

    kind: str

    def open(self, run: RunInfo, resumed: bool) -> Any: ...  # the run's handle; resumed: the ledger has steps
    def ledger(self, run: RunInfo) -> Path: ...  # where the run's last mirrored step is kept
    def log(self, handle: Any, step: int, scalars: Mapping[str, float]) -> None: ...  # flushed when it returns
    def close(self, handle: Any, outcome: str) -> None: ...


class NoMirror:
    """What a worker without --mirror observes with: nothing."""

    def evaluated(self, job, config, step: int, returns, normalized: float | None,
                  losses: Callable[[], Mapping[str, Any]]) -> None:
        pass

    def ended(self, job_id: int, outcome) -> None:
        pass

    def close(self) -> None:
        pass


NO_MIRROR = NoMirror()


class Mirror(NoMirror):
    """Copies evaluations (and the chunk's mean training losses) of each job to every sink that still works."""

    def __init__(self, sinks: Sequence[Sink], engine, sweep: str | None, log: Callable[[str], None]):
        self.sinks = list(sinks)
        self.engine, self.sweep, self.log = engine, sweep, log
        self._runs: dict[int, RunInfo] = {}
        self._open: dict[tuple[str, int], tuple[Any, Path, int]] = {}  # (kind, job id) -> handle, ledger, last step

    def evaluated(self, job, config, step: int, returns, normalized: float | None,
                  losses: Callable[[], Mapping[str, Any]]) -> None:
        if not self.sinks:
            return
        scalars = None
        for sink in list(self.sinks):
            with self._guard(sink):
                handle, ledger, last = self._opened(sink, job, config)
                if step <= last:
                    continue
                if scalars is None:
                    scalars = _scalars(returns, normalized, losses())
                sink.log(handle, step, scalars)
                _write_ledger(ledger, step, self._runs[job.id].run_id)
                self._open[sink.kind, job.id] = handle, ledger, step

    def ended(self, job_id: int, outcome) -> None:
        for sink in list(self.sinks):
            opened = self._open.pop((sink.kind, job_id), None)
            if opened is not None:
                with self._guard(sink):
                    sink.close(opened[0], outcome_name(outcome))
        self._runs.pop(job_id, None)

    def close(self) -> None:
        """Close every run still open (this worker stops with jobs given back)."""
        for _, job_id in list(self._open):
            self.ended(job_id, "stopped")

    # ------------------------------------------------------------------ inside
    def _opened(self, sink: Sink, job, config) -> tuple[Any, Path, int]:
        opened = self._open.get((sink.kind, job.id))
        if opened is None:
            run = self._runs.get(job.id)
            if run is None:
                run = self._runs[job.id] = run_info(self.engine, job, config, self.sweep)
            ledger = sink.ledger(run)
            last = _read_ledger(ledger)
            opened = self._open[sink.kind, job.id] = sink.open(run, last >= 0), ledger, last
        return opened

    @contextmanager
    def _guard(self, sink: Sink) -> Iterator[None]:
        """An exception inside switches the sink off (logged once) instead of reaching the job."""
        try:
            yield
        except Exception as error:
            if sink in self.sinks:
                self._switch_off(sink, error)

    def _switch_off(self, sink: Sink, error: BaseException) -> None:
        self.sinks.remove(sink)
        for kind, job_id in [key for key in self._open if key[0] == sink.kind]:
            handle = self._open.pop((kind, job_id))[0]
            try:
                sink.close(handle, "stopped")
            except Exception:  # already failing: the one line below says so
                pass
        self.log(off_line(sink.kind, error))


def off_line(kind: str, error: BaseException) -> str:
    """The one line a worker logs for a mirror it switches off."""
    return (f"mirror {kind} off for this worker: {type(error).__name__}: {one_line(str(error))[:300]} "
            "(jobs go on; the database has every result)")


def outcome_name(outcome) -> str:
    """'done', 'diverged', 'stopped', 'lost' (a trainer Result's), or 'failed' (an exception)."""
    return "failed" if isinstance(outcome, BaseException) else str(getattr(outcome, "outcome", outcome))


def _scalars(returns, normalized: float | None, losses: Mapping[str, Any]) -> dict[str, float]:
    values = np.asarray(returns, dtype=np.float64)
    scalars = {"eval/return_mean": float(values.mean()), "eval/return_std": float(values.std())}
    if normalized is not None:
        scalars["eval/normalized_score"] = float(normalized)
    for name, value in sorted(losses.items()):
        value = np.asarray(value)
        if value.size == 1 and np.issubdtype(value.dtype, np.number):
            scalars[f"train/{name}"] = float(value.reshape(()))
    return scalars


def _read_ledger(path: Path) -> int:
    """The last step mirrored to a run, -1 when none (no ledger, or one that cannot be read)."""
    try:
        return int(json.loads(path.read_text())["step"])
    except (OSError, ValueError, KeyError, TypeError):
        return -1


def _write_ledger(path: Path, step: int, run_id: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}")
    temporary.write_text(json.dumps({"step": int(step), "run": run_id}))
    os.replace(temporary, path)

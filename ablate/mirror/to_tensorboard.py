"""TensorBoard event files (tensorboardX's writer: no TensorFlow, no torch): one run folder per job,
DIR/sweep/variant/dataset/seedN, with the job's configuration as the run's hparams. Open with
`tensorboard --logdir DIR`.

A folder belongs to the first run (job of one database) that mirrors into it: its ledger names that run. Another
job with the same name (another database, or the sweep planned again after a reset) gets the folder
seedN-<its run id's key and job>, so two runs never share event files or a ledger."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ablate.mirror.names import RunInfo

LEDGER = "ablate-mirrored.json"  # beside the event files; TensorBoard reads only files named *tfevents*
HPARAM_METRICS = ("eval/return_mean", "eval/normalized_score")


class TensorBoardSink:
    kind = "tensorboard"

    def __init__(self, root: str | Path):
        from tensorboardX import SummaryWriter  # here: a machine without the extra fails in the guard

        self.root = Path(root)
        self._writer = SummaryWriter

    def folder(self, run: RunInfo) -> Path:
        """The run's folder: the named one if it is free or already this run's, else one its id names."""
        named = self.root.joinpath(*run.path_parts())
        if _claim(named / LEDGER, run.run_id):
            return named
        own = named.with_name(f"{named.name}-{run.run_id.removeprefix('ablate-')}")
        _claim(own / LEDGER, run.run_id)
        return own

    def ledger(self, run: RunInfo) -> Path:
        return self.folder(run) / LEDGER

    def open(self, run: RunInfo, resumed: bool) -> Any:
        from tensorboardX.summary import hparams

        # event files are named by the second and the host: two attempts within one second need more to differ
        writer = self._writer(logdir=str(self.folder(run)), flush_secs=3600,
                              filename_suffix=f".{os.getpid()}.{time.time_ns()}")
        if not resumed:  # a resumed run has its hparams in its first event file
            for summary in hparams(run.hparams, dict.fromkeys(HPARAM_METRICS, 0.0)):
                writer.file_writer.add_summary(summary)
        return writer

    def log(self, writer, step: int, scalars: Mapping[str, float]) -> None:
        for tag, value in scalars.items():
            writer.add_scalar(tag, value, global_step=step)
        writer.flush()

    def close(self, writer, outcome: str) -> None:
        writer.close()


def _claim(ledger: Path, run_id: str) -> bool:
    """Whether the folder of `ledger` is `run_id`'s: made for it now (the ledger created exclusively, so of two
    workers racing for one folder exactly one gets it), or its ledger already names it. A ledger that names no
    run (written before ledgers named theirs) counts as the run's own; one that cannot be read (a claim being
    written this instant) as another's."""
    ledger.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open(ledger, "x") as file:
            file.write(json.dumps({"step": -1, "run": run_id}))
        return True
    except FileExistsError:
        pass
    try:
        return json.loads(ledger.read_text()).get("run", run_id) == run_id
    except (OSError, ValueError, AttributeError):
        return False

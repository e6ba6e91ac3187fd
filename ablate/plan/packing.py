"""`ablate plan`'s estimate with packing, on a machine with GPUs: from the pack probes workers ran there.

A worker with `--pack auto` on a GPU measures, once per device kind and program shape, the aggregate steps/s
of packs of 1, 2, 4, ... jobs and keeps the best size (ablate.pack.probe, $ABLATE_HOME/pack-probe.json). A
variant whose program was probed then trains at that aggregate rate per GPU (one worker's packs keep a GPU
busy), so its new steps take steps / rate GPU-seconds; variants not probed yet are said to be so, with no
guess: the first worker with --pack auto probes them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from agents.choices import split


def probed_rate(choices: Mapping[str, Any], probes: Mapping[str, Any]) -> tuple[str, int, float] | None:
    """(device kind, pack size, aggregate steps/s) of the probe of this variant's program (its algorithm and
    static choices, at any observation size: the first probed), or None."""
    static = _normal(split(choices)[0])
    for device, shapes in sorted(probes.items()):
        for entry in shapes.values():
            if _normal(entry.get("static", ())) == static:
                size = int(entry["size"])
                return device, size, float(entry["rates"][str(size)])
    return None


@dataclass(frozen=True)
class PackedEstimate:
    seconds: float  # GPU-seconds of the new jobs of the probed variants, packed
    packs: tuple[tuple[str, int], ...]  # (device kind, pack size) of the probes used
    probed: int  # variants with new jobs whose program was probed
    missing: tuple[str, ...]  # labels of the variants with new jobs not probed yet


def estimate(rows: Sequence, choices_by_label: Mapping[str, Mapping[str, Any]],
             probes: Mapping[str, Any]) -> PackedEstimate:
    """The new jobs' time with --pack auto from the probes, over the table's rows (`summary.Row`)."""
    seconds, probed, missing, packs = 0.0, 0, [], set()
    for row in rows:
        if not row.new:
            continue
        found = probed_rate(choices_by_label[row.label], probes)
        if found is None:
            missing.append(row.label)
            continue
        device, size, rate = found
        packs.add((device, size))
        seconds += row.steps / rate
        probed += 1
    return PackedEstimate(seconds, tuple(sorted(packs)), probed, tuple(missing))


def _normal(static) -> str:
    return json.dumps([list(pair) for pair in static], default=str)

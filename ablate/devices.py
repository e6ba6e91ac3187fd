"""Which GPUs this machine offers and which worker runs on which, decided without importing JAX (the pool
never imports it), and the line a worker prints about the device it got.

The GPUs are the ones CUDA_VISIBLE_DEVICES lists when it is set (a scheduler's share of the node: Slurm sets
it), else the ones `nvidia-smi -L` lists; none when JAX_PLATFORMS keeps JAX off CUDA (a cluster task given no
GPU). `ablate run --workers N` places its workers round-robin on them (`placements`): worker i gets GPU
i mod G as its only visible device, and the k workers that share one each get XLA_PYTHON_CLIENT_MEM_FRACTION
= 0.9 / k, the ceiling of its memory pool, as `ablate submit` gives workers that share a GPU.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass

from ablate.cluster.resources import GPU_MEMORY_SHARED


def visible_gpus(environ: Mapping[str, str] = os.environ) -> list[str]:
    """The ids of the GPUs processes started from here may use ([] on a machine without any)."""
    platforms = environ.get("JAX_PLATFORMS", "")
    if platforms and not any(name.strip() in ("cuda", "gpu") for name in platforms.split(",")):
        return []
    visible = environ.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:
        ids = []
        for entry in (part.strip() for part in visible.split(",")):
            if not entry or entry.startswith("-"):
                break  # CUDA stops at the first invalid entry: '-1' hides every device
            ids.append(entry)
        return ids
    try:
        listing = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.TimeoutExpired):
        return []
    return [str(i) for i, line in enumerate(listing.splitlines()) if line.startswith("GPU ")]


@dataclass(frozen=True)
class Placement:
    """Where one worker of a pool runs: a GPU (its id as CUDA_VISIBLE_DEVICES gives it) with a share of its
    memory, or the CPU (gpu None)."""

    gpu: str | None = None
    sharing: int = 1  # workers on that GPU, this one included

    @property
    def memory_fraction(self) -> float | None:
        return None if self.gpu is None else GPU_MEMORY_SHARED / self.sharing

    def environment(self) -> dict[str, str]:
        """The variables the worker process starts with (on top of the pool's own)."""
        if self.gpu is None:
            return {}
        return {"CUDA_VISIBLE_DEVICES": self.gpu, "XLA_PYTHON_CLIENT_MEM_FRACTION": f"{self.memory_fraction:.3f}"}

    def describe(self) -> str:
        if self.gpu is None:
            return "cpu"
        return f"GPU {self.gpu} (1 of {self.sharing} workers on it, {self.memory_fraction:.0%} of its memory each)"


def placements(workers: int, gpus: list[str]) -> list[Placement]:
    """Worker i on GPU i mod len(gpus), or all on the CPU when there is no GPU."""
    if not gpus:
        return [Placement() for _ in range(workers)]
    sharing = [len(range(g, workers, len(gpus))) for g in range(len(gpus))]
    return [Placement(gpus[i % len(gpus)], sharing[i % len(gpus)]) for i in range(workers)]


def jax_device() -> str:
    """The device this (worker) process's JAX computes on, as jobs and logs name it: 'cpu', or
    'gpu 0: NVIDIA H100 80GB HBM3' with CUDA's id of it (CUDA_VISIBLE_DEVICES) when that is set. Imports JAX."""
    import jax

    device = jax.devices()[0]
    if device.platform == "cpu":
        return "cpu"
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    physical = visible.split(",")[device.id] if visible and device.id < len(visible.split(",")) else device.id
    return f"{device.platform} {physical}: {device.device_kind}"


def device_note(device: str, environ: Mapping[str, str] = os.environ) -> str:
    """What the worker's log adds to its device: the share of a GPU's memory it may use, or, when it was given
    a GPU that JAX does not see, that JAX runs on the CPU (jax without CUDA: `pip install -e .[cuda]`)."""
    given, fraction = environ.get("CUDA_VISIBLE_DEVICES"), environ.get("XLA_PYTHON_CLIENT_MEM_FRACTION")
    if device != "cpu":
        return f" ({float(fraction):.0%} of its memory)" if fraction else ""
    if given and visible_gpus(environ):
        return f" (given GPU {given}, which JAX does not see: is jax installed with CUDA, `pip install -e .[cuda]`?)"
    return ""


def accelerated() -> bool:
    """Whether this process's JAX runs on an accelerator. Imports JAX."""
    import jax

    return jax.default_backend() != "cpu"

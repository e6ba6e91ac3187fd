"""Where made datasets live under $ABLATE_HOME, and which exist.

    $ABLATE_HOME/datasets/ablate/<scheme>-<task>/<level>-v0/data/   a Minari dataset per level
    $ABLATE_HOME/generators/<scheme>-<task>/                         generator.json, snapshots, replay buffer
    $ABLATE_HOME/locks/<scheme>-<task>.lock                          one maker per task at a time
"""

from __future__ import annotations

from pathlib import Path

from ablate import settings
from ablate.data.names import DatasetName
from ablate.envs.tasks import GYM_ENVS


def datasets_root() -> Path:
    """A Minari datasets root (MINARI_DATASETS_PATH=this lets minari itself read the made datasets)."""
    return settings.home() / "datasets"


def task_slug(name: DatasetName) -> str:
    return f"{name.scheme}-{name.target}"


def made_dataset_id(name: DatasetName) -> str:
    """dmc:cheetah-run/medium -> 'ablate/dmc-cheetah-run/medium-v0' (the Minari dataset id)."""
    return f"ablate/{task_slug(name)}/{name.level}-v0"


def made_data_path(name: DatasetName) -> Path:
    return datasets_root() / made_dataset_id(name) / "data"


def generator_dir(name: DatasetName) -> Path:
    return settings.home() / "generators" / task_slug(name)


def lock_path(name: DatasetName) -> Path:
    return settings.home() / "locks" / f"{task_slug(name)}.lock"


def is_made(name: DatasetName) -> bool:
    return (made_data_path(name) / "metadata.json").is_file()


def made_env_id(name: DatasetName) -> str:
    return f"dmc:{name.target}" if name.scheme == "dmc" else f"gym:{GYM_ENVS[name.target]}"


def list_made() -> list[tuple[str, Path]]:
    """(dataset name, data folder) of every made dataset, sorted by name."""
    root = datasets_root() / "ablate"
    found = []
    for metadata in sorted(root.glob("*-*/*-v0/data/metadata.json")):
        slug, level = metadata.parents[2].name, metadata.parents[1].name.removesuffix("-v0")
        scheme, task = slug.split("-", 1)
        found.append((f"{scheme}:{task}/{level}", metadata.parent))
    return found

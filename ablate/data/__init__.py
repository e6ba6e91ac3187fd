"""Datasets: one dataset type, loaders for D4RL hdf5 / Minari / RL Unplugged, and a local dataset factory.

    ds = load_dataset("dmc:cheetah-run/medium")      # or gym:..., minari:<id>, d4rl:<file>, rlu:<folder>
    dataset_available("dmc:cheetah-run/medium")      # made already (or the file/folder/id exists)
    make_dataset("dmc:cheetah-run/medium")           # train SAC, roll out, write (under a file lock)

Names are parsed by ablate.data.names. Loading needs no environment: the evaluation env is inferred
(made data and RL Unplugged: their task; D4RL: the file name; Minari: its env spec) or passed as env_id,
and the observation and action sizes are checked against it.
"""

from __future__ import annotations

from pathlib import Path

from ablate.data.dataset import ACTION_TOLERANCE, Dataset
from ablate.data.names import LEVELS, SCHEMES, DatasetName, parse, parse_task
from ablate.errors import UserError

__all__ = [
    "ACTION_TOLERANCE",
    "LEVELS",
    "SCHEMES",
    "Dataset",
    "DatasetName",
    "dataset_available",
    "load_dataset",
    "make_dataset",
    "parse",
    "parse_task",
]


def load_dataset(name: str, env_id: str | None = None, where: str = "dataset") -> Dataset:
    """The dataset `name` names; `env_id` overrides the inferred evaluation env. UserError if unusable."""
    parsed = parse(name, where)
    if parsed.made_locally:
        from ablate.data import local
        from ablate.data.minari_io import load_minari_path

        if not local.is_made(parsed):
            raise UserError(f"{where}: {parsed} is not made yet; make it with "
                            f"`ablate data make {parsed.scheme}:{parsed.target} --levels {parsed.level}`")
        dataset = load_minari_path(local.made_data_path(parsed), str(parsed))
    elif parsed.scheme == "d4rl":
        from ablate.data.d4rl import load_d4rl

        dataset = load_d4rl(parsed.target, str(parsed))
    elif parsed.scheme == "minari":
        from ablate.data.minari_io import load_minari

        dataset = load_minari(parsed.target, str(parsed))
    else:
        from ablate.data.rlu import load_rlu

        dataset = load_rlu(parsed.target, parsed.task, str(parsed))
    if env_id is not None:
        from dataclasses import replace

        from ablate.envs.spec import canonical_env_id

        dataset = replace(dataset, env_id=canonical_env_id(env_id, where))
    check_env(dataset, where)
    return dataset


def check_env(dataset: Dataset, where: str = "dataset") -> None:
    """UserError when the dataset's observation or action size differs from its evaluation env's."""
    if dataset.env_id is None:
        return
    from ablate.envs.spec import env_spec

    spec = env_spec(dataset.env_id, where)
    for field, have, want in (("observations", dataset.obs_dim, spec.obs_dim),
                              ("actions", dataset.act_dim, spec.act_dim)):
        if have != want:
            raise UserError(f"{where}: {dataset.name}: {field}: {have} features per step, but the evaluation "
                            f"env {spec.env_id} has {want}; name the right env for this data")


def dataset_available(name: str) -> bool:
    """Whether `name` can be loaded without making anything: a made level exists under $ABLATE_HOME,
    or the D4RL file / RL Unplugged folder / local Minari dataset is there."""
    parsed = parse(name)
    if parsed.made_locally:
        from ablate.data import local

        return local.is_made(parsed)
    if parsed.scheme == "minari":
        from ablate.data.minari_io import minari_root

        return (minari_root() / parsed.target / "data" / "metadata.json").is_file()
    target = Path(parsed.target).expanduser()
    return target.is_file() if parsed.scheme == "d4rl" else target.is_dir()


def make_dataset(name: str | DatasetName, **options) -> bool:
    """Make a dmc:/gym: dataset (its level, or all `levels=`) under a file lock; see ablate.data.factory."""
    from ablate.data.factory import make_dataset as make

    return make(name, **options)

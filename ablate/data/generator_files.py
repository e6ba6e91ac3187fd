"""What the dataset factory keeps of a generator between runs (under $ABLATE_HOME/generators): the SAC's
snapshots (flax's serialisation, never pickle) and its replay buffer (an .npz read without pickle), and the small
JSON files beside them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ablate.envs.lockstep import Episode
from ablate.errors import UserError


def save_state(path: Path, state) -> None:
    from flax import serialization

    path.write_bytes(serialization.to_bytes(state))


def load_state(path: Path, template):
    from flax import serialization

    try:
        return serialization.from_bytes(template, path.read_bytes())
    except (OSError, ValueError, KeyError) as error:
        raise UserError(f"{path}: cannot restore the SAC snapshot ({error}); remake with --force") from None


def save_replay(path: Path, episodes: list[Episode], done_at: np.ndarray) -> None:
    np.savez(path, observations=np.concatenate([e.observations for e in episodes]),
             actions=np.concatenate([e.actions for e in episodes]),
             rewards=np.concatenate([e.rewards for e in episodes]),
             lengths=np.array([len(e) for e in episodes]), terminated=np.array([e.terminated for e in episodes]),
             truncated=np.array([e.truncated for e in episodes]), seeds=np.array([e.seed for e in episodes]),
             done_at=done_at)


def load_replay(path: Path) -> tuple[list[Episode], np.ndarray]:
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise UserError(f"{path}: cannot read the replay buffer ({error}); remake with --force") from None
    episodes, obs_at, step_at = [], 0, 0
    for length, terminated, truncated, seed in zip(data["lengths"], data["terminated"], data["truncated"],
                                                   data["seeds"], strict=True):
        episodes.append(Episode(data["observations"][obs_at: obs_at + length + 1],
                                data["actions"][step_at: step_at + length], data["rewards"][step_at: step_at + length],
                                bool(terminated), bool(truncated), int(seed)))
        obs_at += length + 1
        step_at += length
    return episodes, data["done_at"]


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def jsonable(value):
    return json.loads(json.dumps(value))

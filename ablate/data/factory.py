"""The dataset factory: D4RL-style levels made locally by the project's own SAC.

    random          uniform random actions
    medium          the SAC snapshot whose evaluated return is closest to random + (expert - random) / 3
    expert          the best evaluated SAC snapshot
    medium-expert   medium and expert together (D4RL: twice the size)
    medium-replay   the replay buffer up to the medium snapshot
    replay          the whole replay buffer (RL Unplugged style)

Policies are rolled out stochastically (sampled actions, as D4RL's); `size` steps per level, whole episodes,
the last one cut; replay levels keep evenly spaced whole episodes when the buffer is larger than `size`.
Reference returns (random: mean over uniform random episodes; expert: the expert snapshot's deterministic
mean) are computed once per task and written into every level's metadata. SAC trains once per task and
seed: its snapshots and replay buffer stay under $ABLATE_HOME/generators, so levels made later reuse them.
One process makes a task at a time (`dataset_lock`: a file lock, and with `database_lock` the database's lock
too, for workers on several machines); the others wait, or with wait=False go do something else.
"""

from __future__ import annotations

import fcntl
import importlib
import json
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import AbstractContextManager, contextmanager
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from ablate.data import local
from ablate.data.generator_files import jsonable, load_replay, load_state, read_json, save_replay, save_state
from ablate.data.names import LEVELS, DatasetName, parse_task, source_of
from ablate.data.progress import Progress
from ablate.envs.lockstep import Episode, Evaluator, episode_seed
from ablate.errors import UserError

DEFAULT_SIZE = 1_000_000  # steps per level, as D4RL
# A lock every machine of a cluster sees, as db.Store.lock: (name, wait) -> context manager yielding held
DatabaseLock = Callable[[str, bool], AbstractContextManager[bool]]
POLICY_LEVELS = ("medium", "expert")


@dataclass(frozen=True)
class GeneratorConfig:
    train_steps: int = 100_000  # env steps of online SAC
    sac: dict[str, Any] = field(default_factory=lambda: {"hidden_dims": [64, 64], "batch_size": 128,
                                                         "policy_lr": 3e-4})  # choice overrides of preset sac
    n_envs: int = 4  # training envs in lockstep
    warmup_steps: int = 5_000  # uniform random actions before the first update
    update_every: int = 1_000  # env steps between update chunks
    updates_per_step: float = 1.0
    eval_every: int = 5_000  # env steps between snapshots
    eval_episodes: int = 5  # deterministic episodes per snapshot evaluation
    reference_episodes: int = 10  # episodes for the random and expert reference returns
    rollout_envs: int = 10  # envs in lockstep for rolling out the levels
    max_episode_steps: int | None = None  # None: the env's own time limit
    medium_fraction: float = 1.0 / 3.0  # medium's place between random (0) and expert (1)


# Per task. Cartpole is sized for the demo: 64-64 nets, batch 128, 100k steps reach ~800 (random ~28) in
# minutes on a CPU (docs/PERFORMANCE.md, "Making datasets"); the 256-256 runs of the other tasks need hours.
GENERATORS: dict[str, GeneratorConfig] = {
    "dmc:cartpole-swingup": GeneratorConfig(train_steps=100_000),
    "dmc:finger-turn_hard": GeneratorConfig(train_steps=500_000, sac={"hidden_dims": [256, 256], "policy_lr": 3e-4}),
    "dmc:cheetah-run": GeneratorConfig(train_steps=500_000, sac={"hidden_dims": [256, 256], "policy_lr": 3e-4}),
    "dmc:walker-walk": GeneratorConfig(train_steps=500_000, sac={"hidden_dims": [256, 256], "policy_lr": 3e-4}),
    "dmc:walker-stand": GeneratorConfig(train_steps=300_000, sac={"hidden_dims": [256, 256], "policy_lr": 3e-4}),
    "dmc:fish-swim": GeneratorConfig(train_steps=1_000_000, sac={"hidden_dims": [256, 256], "policy_lr": 3e-4}),
    "dmc:hopper-hop": GeneratorConfig(train_steps=1_000_000, sac={"hidden_dims": [256, 256], "policy_lr": 3e-4}),
}
GYM_GENERATOR = GeneratorConfig(train_steps=1_000_000, sac={"hidden_dims": [256, 256], "policy_lr": 3e-4},
                                warmup_steps=10_000, eval_every=10_000)


def generator_for(task: DatasetName, overrides: Mapping[str, Any] | None = None) -> GeneratorConfig:
    """The task's generator, with `overrides` (a sweep's make.generator; `sac` merges into the task's) applied."""
    base = GENERATORS.get(f"dmc:{task.target}", GeneratorConfig()) if task.scheme == "dmc" else GYM_GENERATOR
    if not overrides:
        return base
    checked = check_generator(overrides)
    if "sac" in checked:
        checked["sac"] = {**base.sac, **checked["sac"]}
    return replace(base, **checked)


def check_generator(values: Mapping[str, Any]) -> dict[str, Any]:
    """GeneratorConfig overrides checked by name and type; UserError('<key>: why') for the first bad one."""
    from agents.choices import ChoiceError
    from agents.presets import resolve
    from hints import did_you_mean

    defaults = {f.name: f.default_factory() if f.default is MISSING else f.default for f in fields(GeneratorConfig)}
    for key, value in values.items():
        if key not in defaults:
            raise UserError(f"{key}: unknown key{did_you_mean(str(key), defaults)}; keys: {', '.join(defaults)}")
        default = defaults[key]
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if key == "sac":
            if not isinstance(value, dict):
                raise UserError(f"sac: expected a mapping of choices for the sac preset, not {value!r}")
            try:
                resolve("sac", value)
            except ChoiceError as error:
                raise UserError(f"sac: {error}") from None
        elif key == "medium_fraction":
            if not (number and 0 < value < 1):
                raise UserError(f"{key}: must be a number between 0 and 1, not {value!r}")
        elif isinstance(default, float):
            if not (number and value > 0):
                raise UserError(f"{key}: must be a positive number, not {value!r}")
        elif not (value is None and default is None):  # the whole numbers (max_episode_steps may be null)
            least = 0 if key == "warmup_steps" else 1
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise UserError(f"{key}: must be a whole number of at least {least}, not {value!r}")
    return dict(values)


@contextmanager
def dataset_lock(task: DatasetName, wait: bool, database_lock: DatabaseLock | None = None) -> Iterator[bool]:
    """The lock that makes a task's datasets once; yields whether it is held (False only when wait=False and
    another maker holds it). On one machine the file lock under $ABLATE_HOME/locks is enough. Makers on
    several machines (whose file locks on a shared filesystem cannot be trusted: NFS) pass their database's
    lock (`database_lock=store.lock`): it is taken first, as `dataset:<task>`, then the file lock, which
    `ablate data make` (no database) also takes."""
    if database_lock is None:
        with task_lock(local.lock_path(task), wait) as held:
            yield held
        return
    with database_lock(f"dataset:{local.task_slug(task)}", wait) as held_everywhere:
        if not held_everywhere:
            yield False
            return
        with task_lock(local.lock_path(task), wait) as held:
            yield held


@contextmanager
def task_lock(path: Path, wait: bool) -> Iterator[bool]:
    """An exclusive flock on `path`; yields False at once when `wait` is False and another holds it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def make_dataset(name: str | DatasetName, *, levels: Sequence[str] | None = None, size: int = DEFAULT_SIZE,
                 seed: int = 0, generator: GeneratorConfig | None = None, progress: bool = False,
                 wait: bool = True, force: bool = False, log: Callable[[str], None] = lambda line: None,
                 report: Callable[[str, int, int], None] | None = None,
                 database_lock: DatabaseLock | None = None) -> bool:
    """Make the levels of a task that do not exist yet (the name's own level, plus `levels`; all by default).

    True when they all exist afterwards; False only when wait=False and another process is making this task.
    `report(stage, done, total)` is called as each stage (the SAC run, each rollout) advances; an exception
    it raises stops the making (levels written so far are kept). A worker passes `database_lock=store.lock`
    so that makers on other machines using the same database make it once too (see dataset_lock).
    """
    task = parse_task(str(name)) if not isinstance(name, DatasetName) else name
    wanted = _wanted_levels(task, levels, source_of(task).levels)
    if size < 1:
        raise UserError(f"size: must be a positive number of steps, not {size}")
    generator = generator or generator_for(task)
    with dataset_lock(task, wait, database_lock) as held:
        if not held:
            return False
        missing = [level for level in wanted if force or not local.is_made(_level(task, level))]
        for level in wanted:
            if level not in missing:
                log(f"{_level(task, level)} exists: kept")
        if missing:
            maker = importlib.import_module(source_of(task).maker)
            maker.make_levels(task, missing, size=size, seed=seed, generator=generator,
                              progress=Progress(progress, report), force=force, log=log)
    return True


def _wanted_levels(task: DatasetName, levels: Sequence[str] | None, known: Sequence[str] = LEVELS) -> list[str]:
    chosen = list(levels or [])
    if task.level and task.level not in chosen:
        chosen.insert(0, task.level)
    if not chosen:
        chosen = list(known)
    for level in chosen:
        if level not in known:
            from hints import did_you_mean

            raise UserError(f"levels: unknown level {level!r}{did_you_mean(level, known)}; levels: {', '.join(known)}")
    if "medium-expert" in chosen:  # made of these two, which are written too
        chosen += list(POLICY_LEVELS)
    return sorted(set(chosen), key=LEVELS.index)


def _level(task: DatasetName, level: str) -> DatasetName:
    return replace(task, level=level)


# ---------------------------------------------------------------------- making
class _Generated:
    """A task's trained generator: policies for medium and expert, the replay buffer, reference returns."""

    def __init__(self, task: DatasetName, seed: int, generator: GeneratorConfig, progress: Progress,
                 force: bool, log: Callable[[str], None]):
        from agents.presets import resolve

        self.task, self.seed, self.generator = task, seed, generator
        self.env_id = source_of(task).env_of(task)
        self.sac_config = resolve("sac", generator.sac)
        folder = local.generator_dir(task)
        info_file = folder / "generator.json"
        recorded = read_json(info_file)
        wanted = {"seed": seed, "generator": jsonable(asdict(generator)), "sac": jsonable(self.sac_config)}
        if recorded and not force and all(recorded.get(k) == v for k, v in wanted.items()):
            log(f"{task.scheme}:{task.target}: reusing the SAC run in {folder}")
            self.info = recorded
            self.states = {level: load_state(folder / f"{level}.msgpack", self._template())
                           for level in POLICY_LEVELS}
            self.replay, self.replay_done_at = load_replay(folder / "replay.npz")
            return
        if recorded and not force:
            raise UserError(f"{task.scheme}:{task.target}: its datasets were made with seed {recorded.get('seed')} "
                            f"and another generator config; remake every level with --force")
        self._train(folder, wanted, progress, log)

    def _agent(self):
        import agents
        from ablate.envs.spec import env_spec

        spec = env_spec(self.env_id)
        return agents.make_agent(self.sac_config, spec.obs_dim, spec.act_dim)

    def _template(self):
        import jax

        import agents

        total = max(1, int(self.generator.train_steps * self.generator.updates_per_step))
        return self._agent().init(jax.random.key(0), agents.hyperparameters(self.sac_config, total))

    def _train(self, folder: Path, wanted: dict, progress: Progress, log: Callable[[str], None]) -> None:
        from ablate.data.online import train_sac

        started = time.perf_counter()
        bar = progress.task(f"SAC on {self.env_id}", self.generator.train_steps)
        run = train_sac(self.env_id, self.sac_config, self.generator, self.seed,
                        on_progress=lambda step, ret: bar.update(step, ret))
        bar.done()
        trained_seconds = time.perf_counter() - started
        evaluator = Evaluator(self.env_id, self.generator.reference_episodes, self.generator.max_episode_steps)
        reference_seed = episode_seed(self.seed, 77)
        random_return = float(np.mean(evaluator.evaluate(_random_policy(evaluator.act_dim),
                                                         self.generator.reference_episodes, reference_seed)))
        expert = max(run.snapshots, key=lambda s: (s.mean_return, s.step))
        agent = self._agent()
        expert_return = float(np.mean(evaluator.evaluate(_policy(agent, expert.state, True),
                                                         self.generator.reference_episodes, reference_seed)))
        if not expert_return > random_return:
            raise UserError(f"{self.env_id}: SAC did not beat the random policy in {self.generator.train_steps} "
                            f"steps (expert {expert_return:.1f} <= random {random_return:.1f}); train longer")
        target = random_return + self.generator.medium_fraction * (expert_return - random_return)
        before = [s for s in run.snapshots if s.step <= expert.step]
        medium = min(before, key=lambda s: (abs(s.mean_return - target), s.step))
        self.states = {"medium": medium.state, "expert": expert.state}
        self.replay, self.replay_done_at = run.episodes, np.asarray(run.episode_done_at, np.int64)
        self.info = {**wanted, "env_id": self.env_id, "ref_min_return": random_return,
                     "ref_max_return": expert_return, "medium_target_return": target,
                     "medium": {"step": medium.step, "eval_return": medium.mean_return},
                     "expert": {"step": expert.step, "eval_return": expert.mean_return},
                     "curve": [[s.step, s.mean_return] for s in run.snapshots],
                     "train_seconds": round(trained_seconds, 1)}
        folder.mkdir(parents=True, exist_ok=True)
        for level in POLICY_LEVELS:
            save_state(folder / f"{level}.msgpack", self.states[level])
        save_replay(folder / "replay.npz", self.replay, self.replay_done_at)
        (folder / "generator.json").write_text(json.dumps(self.info, indent=1))
        log(f"SAC on {self.env_id}: {trained_seconds:.0f} s; random {random_return:.1f}, medium "
            f"{medium.mean_return:.1f} (step {medium.step}), expert {expert_return:.1f} (step {expert.step})")

    def episodes(self, level: str, size: int, made: dict[str, list[Episode]], progress: Progress) -> list[Episode]:
        if level == "medium-expert":
            return self._or_read("medium", made) + self._or_read("expert", made)
        if level in ("medium-replay", "replay"):
            episodes = self.replay
            if level == "medium-replay":
                limit = self.info["medium"]["step"]
                episodes = [e for e, done in zip(self.replay, self.replay_done_at, strict=True) if done <= limit]
            return _fit(episodes, size)
        evaluator = Evaluator(self.env_id, self.generator.rollout_envs, self.generator.max_episode_steps)
        act_fn = (_random_policy(evaluator.act_dim) if level == "random"
                  else _policy(self._agent(), self.states[level], False))
        bar = progress.task(f"roll out {level}", size)
        episodes = evaluator.collect(act_fn, size, episode_seed(self.seed, 1000 + LEVELS.index(level)),
                                     on_episode=lambda steps, ret: bar.advance(steps, ret))
        bar.done()
        return episodes

    def _or_read(self, level: str, made: dict[str, list[Episode]]) -> list[Episode]:
        if level in made:
            return made[level]
        return read_episodes(local.made_data_path(_level(self.task, level)))

    def metadata(self, level: str, size: int, episodes: list[Episode]) -> dict[str, Any]:
        info = {key: self.info[key] for key in ("seed", "generator", "sac", "env_id", "ref_min_return",
                                                "ref_max_return", "medium_target_return")}
        policy = {k: self.info[k] for k in POLICY_LEVELS if k in level}
        return {**info, "name": str(_level(self.task, level)), "level": level, "size": size,
                "steps": int(sum(len(e) for e in episodes)), "policies": policy,
                "description": f"{level} data of {self.env_id} from the ablate dataset factory (SAC)"}


def make_levels(task: DatasetName, missing: list[str], *, size: int, seed: int, generator: GeneratorConfig,
                progress: Progress, force: bool, log: Callable[[str], None]) -> None:
    """The levels of a dmc:/gym: task from the project's SAC (the maker its MadeSource names)."""
    from ablate.data.minari_io import write_minari
    from ablate.envs.spec import env_spec

    with progress:
        generated = _Generated(task, seed, generator, progress, force, log)
        spec = env_spec(generated.env_id)
        made: dict[str, list[Episode]] = {}
        # medium and expert before medium-expert, which is made of them
        for level in sorted(missing, key=lambda lv: (lv == "medium-expert", LEVELS.index(lv))):
            episodes = generated.episodes(level, size, made, progress)
            made[level] = episodes
            name = _level(task, level)
            write_minari(local.made_data_path(name), local.made_dataset_id(name), episodes, spec.obs_dim,
                         spec.act_dim, generated.metadata(level, size, episodes))
            returns = [float(e.rewards.sum()) for e in episodes]
            log(f"{name}: {sum(len(e) for e in episodes)} steps, {len(episodes)} episodes, mean return "
                f"{np.mean(returns):.1f}")


# ---------------------------------------------------------------------- pieces
def _random_policy(act_dim: int):
    import jax

    def act(observations, key):
        return jax.random.uniform(key, (len(observations), act_dim), minval=-1.0, maxval=1.0)

    return act


def _policy(agent, state, deterministic: bool):
    return lambda observations, key: agent.act(state, observations, key, deterministic)


def _fit(episodes: list[Episode], size: int) -> list[Episode]:
    """Evenly spaced whole episodes, `size` steps at most (the last cut to fit); all of them if they fit."""
    total = sum(len(e) for e in episodes)
    if total <= size:
        return list(episodes)
    count = max(1, math.ceil(size / (total / len(episodes))))
    while True:  # the fewest evenly spaced episodes that hold `size` steps
        chosen = [episodes[i] for i in np.unique(np.linspace(0, len(episodes) - 1, count).round().astype(int))]
        if sum(len(e) for e in chosen) >= size or count >= len(episodes):
            break
        count += 1
    kept, steps = [], 0
    for episode in chosen:
        room = size - steps
        if room <= 0:
            break
        if len(episode) > room:
            episode = Episode(episode.observations[: room + 1], episode.actions[:room], episode.rewards[:room],
                              False, True, episode.seed)
        kept.append(episode)
        steps += len(episode)
    return kept


def read_episodes(data_path: Path) -> list[Episode]:
    from minari.dataset.minari_dataset import MinariDataset

    dataset = MinariDataset(data_path)
    return [Episode(np.asarray(e.observations, np.float32), np.asarray(e.actions, np.float32),
                    np.asarray(e.rewards, np.float32), bool(e.terminations[-1]), bool(e.truncations[-1]), 0)
            for e in dataset.iterate_episodes()]

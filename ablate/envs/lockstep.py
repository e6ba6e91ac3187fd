"""E environments stepped in lockstep, one batched policy call per step: evaluation and data collection;
and K policies (a pack of jobs) on K x E environments, still one batched call per step (PackEvaluator).

Each of the E slots plays one episode at a time; when its episode ends it starts the next one not yet
started, so early terminations (gymnasium Hopper falling) leave no slot idle while episodes remain.
Episode i always starts from `episode_seed(seed, i)`, whichever slot plays it, so a deterministic policy
gets the same returns for any E. The policy is called as `act_fn(observations[E, obs_dim], key)` and must
return actions[E, act_dim] in [-1, 1]; pass a jitted function (it is called once per step, never re-jitted
here) and build the Evaluator once per job so its envs are reused across evaluations.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ablate.envs.spec import Env, canonical_env_id, make_env

ActFn = Callable[[np.ndarray, object], object]

DEFAULT_N_ENVS = 25


@functools.cache
def jitted_fold_in():
    import jax

    return jax.jit(jax.random.fold_in)  # one dispatch per step; the eager op costs several


def episode_seed(seed: int, episode: int) -> int:
    """A 32-bit seed for episode `episode` of a run seeded `seed`, distinct across both."""
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


@dataclass(frozen=True)
class Episode:
    """One recorded episode: T steps, T + 1 observations."""

    observations: np.ndarray  # [T + 1, obs_dim] float32
    actions: np.ndarray  # [T, act_dim] float32
    rewards: np.ndarray  # [T] float32
    terminated: bool  # the last step ended in a terminal state
    truncated: bool  # the last step hit the time limit (or the collection's cut)
    seed: int

    def __len__(self) -> int:
        return len(self.rewards)


class _Slot:
    """The episode an env is playing now, and its recording buffers when recording."""

    def __init__(self, env: Env, record: bool):
        self.env = env
        self.episode = -1
        self.seed = 0
        self.steps = 0
        self.total = 0.0
        if record:
            limit = env.max_episode_steps
            self.observations = np.zeros((limit + 1, env.obs_dim), np.float32)
            self.actions = np.zeros((limit, env.act_dim), np.float32)
            self.rewards = np.zeros(limit, np.float32)

    def recorded(self, terminated: bool, truncated: bool) -> Episode:
        t = self.steps
        return Episode(self.observations[: t + 1].copy(), self.actions[:t].copy(), self.rewards[:t].copy(),
                       terminated, truncated, self.seed)


class Evaluator:
    """A pool of E environments of one task, kept for every evaluation (and collection) of a job."""

    def __init__(self, env_id: str, n_envs: int = DEFAULT_N_ENVS, max_episode_steps: int | None = None):
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, not {n_envs}")
        self.env_id = canonical_env_id(env_id)
        self.envs = [make_env(self.env_id, max_episode_steps) for _ in range(n_envs)]
        self.obs_dim = self.envs[0].obs_dim
        self.act_dim = self.envs[0].act_dim
        self.max_episode_steps = self.envs[0].max_episode_steps

    def evaluate(self, act_fn: ActFn, n_episodes: int, seed: int) -> np.ndarray:
        """Every episode's undiscounted return, in episode order (float64, shape [n_episodes])."""
        returns, _ = self._run(act_fn, seed, n_episodes=n_episodes, n_steps=None, record=False)
        return returns

    def collect(self, act_fn: ActFn, n_steps: int, seed: int,
                on_episode: Callable[[int, float], None] | None = None) -> list[Episode]:
        """Whole episodes in episode order, `n_steps` steps in all: the last one is cut (truncated) to fit.

        `on_episode(steps, return)` is called as each episode ends (for a progress display).
        """
        _, episodes = self._run(act_fn, seed, n_episodes=None, n_steps=n_steps, record=True,
                                on_episode=on_episode)
        kept, total = [], 0
        for episode in episodes:
            if total >= n_steps:
                break
            room = n_steps - total
            if len(episode) > room:
                episode = Episode(episode.observations[: room + 1], episode.actions[:room],
                                  episode.rewards[:room], False, True, episode.seed)
            kept.append(episode)
            total += len(episode)
        return kept

    def _run(self, act_fn: ActFn, seed: int, n_episodes: int | None, n_steps: int | None, record: bool,
             on_episode: Callable[[int, float], None] | None = None) -> tuple[np.ndarray, list[Episode]]:
        import jax

        run = _Run(self.envs, seed, n_episodes, n_steps, record, on_episode)
        key = jax.random.key(seed)
        step_key = jitted_fold_in()
        step = 0
        while run.active:
            run.advance(act_fn(run.observations, step_key(key, step)))
            step += 1
        return run.results()


class _Run:
    """The episodes one policy plays on a set of envs: which episode each env plays, the next one to start,
    every finished return (and recording). `advance` takes the policy's actions for all the envs."""

    def __init__(self, envs: list[Env], seed: int, n_episodes: int | None, n_steps: int | None, record: bool,
                 on_episode: Callable[[int, float], None] | None = None):
        self.slots = [_Slot(env, record) for env in envs]
        self.seed, self.n_episodes, self.n_steps, self.record = seed, n_episodes, n_steps, record
        self.on_episode = on_episode
        self.max_episode_steps = envs[0].max_episode_steps
        self.observations = np.zeros((len(envs), envs[0].obs_dim), np.float32)
        self.returns: dict[int, float] = {}
        self.finished: dict[int, Episode] = {}
        self.started = 0
        self.completed_steps = 0
        for index, slot in enumerate(self.slots):
            if self._may_start():
                self._start(index, slot)
        self.active = [i for i, s in enumerate(self.slots) if s.episode >= 0]

    def _may_start(self) -> bool:
        if self.n_episodes is not None:
            return self.started < self.n_episodes
        # Start another episode only while the ones in flight, even at full length, fall short.
        in_flight = sum(self.max_episode_steps for s in self.slots if s.episode >= 0)
        return self.completed_steps + in_flight < self.n_steps

    def _start(self, index: int, slot: _Slot) -> None:
        slot.episode, slot.seed, slot.steps, slot.total = self.started, episode_seed(self.seed, self.started), 0, 0.0
        self.observations[index] = slot.env.reset(slot.seed)
        if self.record:
            slot.observations[0] = self.observations[index]
        self.started += 1

    def advance(self, policy_actions) -> None:
        """One step of every active env with its row of `policy_actions` (clipped to [-1, 1])."""
        actions = np.clip(np.asarray(policy_actions, np.float32), -1.0, 1.0)
        still_active = []
        for index in self.active:
            slot = self.slots[index]
            action = actions[index]
            observation, reward, terminated, truncated = slot.env.step(action)
            if self.record:
                slot.actions[slot.steps] = action
                slot.rewards[slot.steps] = reward
                slot.observations[slot.steps + 1] = observation
            slot.steps += 1
            slot.total += reward
            self.observations[index] = observation
            if not (terminated or truncated):
                still_active.append(index)
                continue
            self.returns[slot.episode] = slot.total
            self.completed_steps += slot.steps
            if self.on_episode is not None:
                self.on_episode(slot.steps, slot.total)
            if self.record:
                self.finished[slot.episode] = slot.recorded(terminated, truncated)
            slot.episode = -1
            if self._may_start():
                self._start(index, slot)
                still_active.append(index)
        self.active = still_active

    def results(self) -> tuple[np.ndarray, list[Episode]]:
        order = sorted(self.returns)
        return (np.array([self.returns[i] for i in order], np.float64),
                [self.finished[i] for i in order if i in self.finished])


class PackEvaluator:
    """K policies of one task evaluated together (a pack of jobs): K groups of E envs, and per step ONE call
    `act_many(observations[K, E, obs_dim], keys[K]) -> actions[K, E, act_dim]` for all of them. Member k
    plays its episodes as `Evaluator.evaluate` would with its own seed: the same episode seeds, and at step
    t the policy key fold_in(key(seed_k), t); so a deterministic policy gets the returns it gets alone."""

    def __init__(self, env_id: str, n_members: int, n_envs: int = DEFAULT_N_ENVS,
                 max_episode_steps: int | None = None):
        if n_members < 1 or n_envs < 1:
            raise ValueError(f"a pack evaluator needs members and envs, not {n_members} x {n_envs}")
        self.env_id = canonical_env_id(env_id)
        self.groups = [[make_env(self.env_id, max_episode_steps) for _ in range(n_envs)] for _ in range(n_members)]
        self.obs_dim, self.act_dim = self.groups[0][0].obs_dim, self.groups[0][0].act_dim

    def evaluate(self, act_many: Callable, n_episodes: Sequence[int], seeds: Sequence[int]) -> list[np.ndarray]:
        """Every episode's return of each member, in episode order; a member given 0 episodes gets none
        (its rows of the batched call are computed and ignored)."""
        import jax
        import jax.numpy as jnp

        if not len(n_episodes) == len(seeds) == len(self.groups):
            raise ValueError(f"{len(self.groups)} members, {len(n_episodes)} episode counts, {len(seeds)} seeds")
        runs = [_Run(envs, seed, count, None, record=False) if count else None
                for envs, count, seed in zip(self.groups, n_episodes, seeds, strict=True)]
        observations = np.zeros((len(self.groups), len(self.groups[0]), self.obs_dim), np.float32)
        keys = jnp.stack([jax.random.key(int(seed)) for seed in seeds])
        step_keys = jitted_fold_in_many()
        step = 0
        while any(run is not None and run.active for run in runs):
            for k, run in enumerate(runs):
                if run is not None:
                    observations[k] = run.observations
            actions = np.asarray(act_many(observations, step_keys(keys, step)))
            step += 1
            for k, run in enumerate(runs):
                if run is not None and run.active:
                    run.advance(actions[k])
        return [np.zeros(0, np.float64) if run is None else run.results()[0] for run in runs]


@functools.cache
def jitted_fold_in_many():
    import jax

    return jax.jit(jax.vmap(jax.random.fold_in, in_axes=(0, None)))


def evaluate(act_fn: ActFn, env_id: str, n_episodes: int, seed: int, n_envs: int | None = None,
             evaluator: Evaluator | None = None, max_episode_steps: int | None = None) -> np.ndarray:
    """Every episode's return of `n_episodes` episodes (distinct seeds), E envs in lockstep.

    Pass a kept `evaluator` to reuse its envs (building a dm_control env costs ~60 ms); otherwise
    min(n_episodes, 25) envs are built for this call.
    """
    if evaluator is None:
        evaluator = Evaluator(env_id, n_envs or min(n_episodes, DEFAULT_N_ENVS), max_episode_steps)
    elif canonical_env_id(env_id) != evaluator.env_id:
        raise ValueError(f"evaluator is for {evaluator.env_id}, not {env_id}")
    return evaluator.evaluate(act_fn, n_episodes, seed)

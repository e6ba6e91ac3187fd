"""A pack's training loop: K jobs that share one compiled program, trained and evaluated together.

Each member is the job it stands for, as `ablate.trainer.Trainer` would run it alone: its state starts from its
seed or resumes from its own newest checkpoint, chunk keys derive from its seed and its own step, it is
evaluated after every chunk with its own evaluation seed, and its evaluation row is written before its
checkpoint (the same folders, in the same format, as alone). So a member's results do not depend on its
pack, to the float tolerance of a batched program (vmapped matmuls may round differently from single
ones), and a member killed with its worker resumes from its checkpoint in any pack, or alone.

Per chunk: ONE program trains every member (`Agent.train_chunk_stacked`: the members' datasets stacked on the
device, each member sampling within its own; episodic agents, whose samplers read Episodes, train one
`train_chunk_many` per dataset), ONE lockstep evaluation plays every member's episodes (K x E envs, one
batched policy call per step), then each member's row and checkpoint are written. A member whose losses or
parameters turn non-finite ends diverged at its step; one that reaches its last step ends done; one whose
lease is lost (cancelled, pruned, expired) leaves without a further write; each is frozen (masked: its slot
keeps its last state) while the others go on. `stop` ends the pack at the next chunk boundary, every member
still in it stopped.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ablate.checkpoints import CheckpointDir
from ablate.disk import is_disk_full
from ablate.envs.lockstep import DEFAULT_N_ENVS, PackEvaluator
from ablate.trainer import (
    Result,
    Settings,
    Trainer,
    checkpoint,
    divergence,
    eval_seed,
    normalized_mean,
    start,
)
from agents.choices import with_defaults

MAX_PACK_ENVS = 400  # evaluation envs of one pack; members get fewer than alone's 25 past 16 (same returns)


class PackError(RuntimeError):
    """Jobs claimed together that cannot share a program after all (their key promised they could)."""


@dataclass(eq=False)
class Member:
    """One job of a pack: its slot in the stacked states, where it stands, and why it left (None: still in)."""

    job: Any
    checkpoints: CheckpointDir
    config: dict = field(default_factory=dict)
    ready: Any = None  # (dataset, device data, agent, observation stats) from Trainer.prepare_data
    step: int = 0
    start_step: int = 0
    train_key: Any = None
    state: Any = None  # until the states are stacked
    rate: float = 0.0
    left: bool = False


# Called when a member leaves the pack for good: (job, Result) for done or diverged, (job, error) for a
# member that could not be prepared or whose checkpoint could not be written.
Ended = Callable[[Any, "Result | Exception"], None]


class PackTrainer:
    """Runs packs in one process, reusing `trainer`'s caches (datasets, device data, agents)."""

    def __init__(self, trainer: Trainer, log: Callable[[str], None] = print):
        self.trainer, self.log = trainer, log
        self._evaluators: dict[tuple[str, int, int], PackEvaluator] = {}
        self.timings: list[dict[str, Any]] = []

    def run(self, jobs: Sequence[Any], store, checkpoint_dirs: Sequence[CheckpointDir], stop: threading.Event,
            lost: Callable[[int], bool], progress: Callable[[int, int, float], None], ended: Ended) -> dict[int, Result]:
        """Train the pack until every member has left or `stop` is set; `ended` hears of each member that
        ends. Returns the stopped members' results by job id (members that left are not in it)."""
        entered = time.perf_counter()
        members = self._start_members(jobs, store, checkpoint_dirs, ended)
        if not members:
            return {}
        agent, settings = members[0].ready[2], Settings.of(members[0].job.config)
        train = _Program(agent, members)
        states = _stack([member.state for member in members])
        evaluator = self._evaluator(members[0].ready[0].env_id, len(members), settings.eval_episodes)
        timing = {"jobs": [m.job.id for m in members], "start_steps": [m.step for m in members],
                  "prepare": time.perf_counter() - entered, "chunks": [], "evals": [], "checkpoints": []}
        self.timings.append(timing)
        for member in members:
            progress(member.job.id, member.step, 0.0)
            if member.step >= settings.steps:  # its final checkpoint was written before its worker died
                self._leave(member, ended, Result("done", member.step))
        n = settings.eval_every  # steps are a multiple of it in a pack (ablate.pack.key)
        while True:
            for member in members:
                if not member.left and lost(member.job.id):
                    member.left = True  # taken away: nothing more is written for it
            active = [not member.left for member in members]
            if not any(active):
                return {}
            if stop.is_set():
                return {m.job.id: Result("stopped", m.step) for m in members if not m.left}
            started = time.perf_counter()
            # --- train a chunk: member k's key derives from its seed and its own step, as alone
            keys = jnp.stack([jax.random.fold_in(m.train_key, m.step) for m in members])
            trained, metrics = train(states, keys, n)
            finite = np.asarray(_finite_members(trained, metrics))
            states = _keep(jnp.asarray(np.logical_and(active, finite)), trained, states)
            jax.block_until_ready(states)
            timing["chunks"].append(time.perf_counter() - started)
            for k, member in enumerate(members):
                if active[k] and not finite[k]:
                    own = {name: np.asarray(value)[k] for name, value in metrics.items()}
                    self._leave(member, ended, Result("diverged", member.step + n, divergence(own, member.step, n)))
                elif active[k]:
                    member.step += n
                    member.rate = n / timing["chunks"][-1]
            # --- evaluate every member in one lockstep run, then write each row, then each checkpoint
            started = time.perf_counter()
            returns = evaluator.evaluate(
                _act_many(agent, states, members),
                [0 if m.left else settings.eval_episodes for m in members],
                [eval_seed(m.job.seed, m.step) for m in members])
            for k, member in enumerate(members):
                if not member.left:
                    store.write_eval(member.job.id, member.step, time.time(), [float(r) for r in returns[k]],
                                     normalized_mean(member.ready[0], returns[k]))
            timing["evals"].append(time.perf_counter() - started)
            started = time.perf_counter()
            for k, member in enumerate(members):
                if not member.left:
                    self._checkpoint(member, jax.tree.map(lambda leaf, k=k: leaf[k], states), settings, store, ended)
            timing["checkpoints"].append(time.perf_counter() - started)
            for member in members:
                if not member.left:
                    progress(member.job.id, member.step, member.rate)

    # ------------------------------------------------------------------ members
    def _start_members(self, jobs, store, checkpoint_dirs, ended: Ended) -> list[Member]:
        """Each job prepared and resumed on its own: one whose data or checkpoint fails leaves at once
        (a full disk stops the pack), the others form the pack."""
        members = []
        for job, folder in zip(jobs, checkpoint_dirs, strict=True):
            member = Member(job, folder, with_defaults(job.config))
            try:
                member.ready = self.trainer.prepare_data(member.config)
                agent = member.ready[2]
                member.state, member.step, member.train_key = start(
                    job, agent, member.config, Settings.of(job.config), store, folder, self.log)
            except Exception as error:
                if is_disk_full(error):
                    raise
                ended(job, error)
                continue
            member.start_step = member.step
            members.append(member)
        if members:
            lead = members[0]
            for member in members[1:]:
                if (member.ready[2] is not lead.ready[2] or member.ready[0].env_id != lead.ready[0].env_id
                        or Settings.of(member.job.config) != Settings.of(lead.job.config)):
                    raise PackError(f"jobs {lead.job.id} and {member.job.id} were packed together but do not "
                                    "share a program (agent, env or schedule)")
        return members

    def _leave(self, member: Member, ended: Ended, outcome) -> None:
        member.left = True
        ended(member.job, outcome)

    def _checkpoint(self, member: Member, state, settings: Settings, store, ended: Ended) -> None:
        final = member.step >= settings.steps
        try:
            checkpoint(member.job, state, member.step, final, store, member.checkpoints)
        except Exception as error:
            if is_disk_full(error):
                raise
            self._leave(member, ended, error)  # a CheckpointWriteError: this member's attempt fails
            return
        if final:
            self._leave(member, ended, Result("done", member.step))

    def _evaluator(self, env_id: str, n_members: int, episodes: int) -> PackEvaluator:
        n_envs = max(1, min(episodes, DEFAULT_N_ENVS, MAX_PACK_ENVS // n_members))
        key = (env_id, n_members, n_envs)
        if key not in self._evaluators:
            self._evaluators.clear()  # one pack's envs at a time
            self._evaluators[key] = PackEvaluator(env_id, n_members, n_envs)
        return self._evaluators[key]


class _Program:
    """The chunk program of a pack: (states, keys, n) -> (states, metrics), every member in one call. Members
    on transitions sample from their datasets stacked on the device; episodic members train one vmapped
    program per dataset (their samplers read Episodes, which do not stack)."""

    def __init__(self, agent, members: Sequence[Member]):
        self.agent = agent
        sources: dict[int, int] = {}
        datas = []
        for member in members:
            data = member.ready[1]
            if id(data) not in sources:
                sources[id(data)] = len(datas)
                datas.append(data)
        self.sources = np.array([sources[id(m.ready[1])] for m in members], np.int32)
        self.datas = datas
        if not agent.episodic:
            rows = [int(d.rewards.shape[0]) for d in datas]
            self.sizes = np.array([rows[s] for s in self.sources], np.int32)
            self.stacked = _stack([jax.tree.map(lambda c, r=r: _pad(c, max(rows) - r), d) for d, r in zip(datas, rows, strict=True)])

    def __call__(self, states, keys, n: int):
        if not self.agent.episodic:
            return self.agent.train_chunk_stacked(states, self.stacked, self.sources, self.sizes, keys, n)
        trained, metrics = states, None
        for source, data in enumerate(self.datas):
            index = jnp.asarray(np.flatnonzero(self.sources == source))
            part, part_metrics = self.agent.train_chunk_many(_take(states, index), data, keys[index], n)
            trained = jax.tree.map(lambda whole, new, index=index: whole.at[index].set(new), trained, part)
            if metrics is None:
                metrics = jax.tree.map(lambda m: jnp.zeros((len(self.sources),) + m.shape[1:], m.dtype), part_metrics)
            metrics = jax.tree.map(lambda whole, new, index=index: whole.at[index].set(new), metrics, part_metrics)
        return trained, metrics


def _act_many(agent, states, members: Sequence[Member]) -> Callable:
    """act_many(observations[K, E, obs_dim], keys[K]) for the pack evaluator: every member's deterministic
    policy in one call, each member's observations standardised as alone when it normalises them."""
    program = _batched_act(agent)
    stats = [m.ready[3] for m in members]

    def act_many(observations, keys):
        if any(s is not None for s in stats):
            observations = observations.copy()
            for k, own in enumerate(stats):
                if own is not None:
                    observations[k] = (np.asarray(observations[k], np.float32) - own[0]) / own[1]
        return program(states, observations, keys)

    return act_many


@functools.lru_cache(maxsize=8)
def _batched_act(agent):
    return jax.jit(jax.vmap(lambda state, observations, key: agent.act(state, observations, key, True)))


@jax.jit
def _finite_members(states, metrics):
    """[K] bool: member k's floating state leaves and metrics are all finite."""
    leaves = [leaf for leaf in jax.tree.leaves((states, metrics)) if jnp.issubdtype(leaf.dtype, jnp.floating)]
    return jnp.stack([jnp.isfinite(leaf.reshape(leaf.shape[0], -1)).all(axis=1) for leaf in leaves]).all(axis=0)


@jax.jit
def _keep(mask, new, old):
    """Member k's new state where mask[k], else its old one (frozen)."""
    return jax.tree.map(lambda n, o: jnp.where(mask.reshape((-1,) + (1,) * (n.ndim - 1)), n, o), new, old)


def _stack(trees):
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *trees)


def _take(tree, index):
    return jax.tree.map(lambda leaf: leaf[index], tree)


def _pad(column, extra: int):
    return jnp.pad(column, [(0, extra)] + [(0, 0)] * (column.ndim - 1)) if extra else column

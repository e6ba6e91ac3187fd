"""Each choice that makes the paper's text and the seed's code one flip apart changes the update it
names: the same fixed parameters, batch and key give other losses (or, for a change of parametrisation
with the same initial values, another program), and the reports label both values."""

import jax
import numpy as np
import pytest
from fixed_states import agent_and_state, fresh, target

from agents.choices import CHOICES
from agents.presets import resolve

REPLACED = dict(policy=fresh("policy"), critic=fresh("critic"), target_critic=target("target_critic"))
CRR = dict(REPLACED, target_policy=target("target_policy"))


def metrics_of(preset, overrides, batch, replaced):
    _, agent, state = agent_and_state(preset, overrides, **replaced)
    _, metrics = agent.update(state, batch, jax.random.key(11))
    return {name: float(value) for name, value in metrics.items()}


# (preset, base overrides, the choice, its other value, a metric the flip must move)
PROBES = [
    ("sac", {}, "policy_activation", "same", "actor_loss", REPLACED),
    ("cql_plus", {}, "policy_activation", "relu", "actor_loss", REPLACED),
    ("crr_plus", {"policy_log_std_affine": False}, "policy_log_std_offset", 0.0, "actor_loss", CRR),
    ("iql", {}, "policy_log_std_max", -0.5, "actor_loss", dict(REPLACED, value=fresh("value"))),
    ("crr_plus", {"tanh_squash": False, "policy_log_std_offset": 1.0}, "nonts_clip_train", False, "advantage", CRR),
    ("crr_plus", {}, "crr.critic_loss", "mse", "critic_loss", CRR),
    ("crr_plus", {}, "crr.critic_expectile", 0.5, "critic_loss", CRR),
    ("sac", {}, "sac.backup", "sample", "critic_loss", REPLACED),
    ("sac", {}, "sac.backup_samples", 3, "critic_loss", REPLACED),
    ("sac", {}, "sac.backup_entropy", True, "critic_loss", REPLACED),
    ("crr_plus", {}, "policy_log_std_affine", False, "actor_loss", CRR),
]
NUMERIC = [probe for probe in PROBES if not CHOICES[probe[2]].static]  # one compiled program for both values
STRUCTURAL = [probe for probe in PROBES if CHOICES[probe[2]].static]


def _ids(probes):
    return [f"{probe[0]}-{probe[2]}" for probe in probes]


def check_flip(batch, preset, base, key, value, metric, replaced):
    before = metrics_of(preset, base, batch, replaced)
    after = metrics_of(preset, {**base, key: value}, batch, replaced)
    assert abs(after[metric] - before[metric]) > 1e-4 * max(1.0, abs(before[metric]))
    assert CHOICES[key].label(value) != CHOICES[key].label(resolve(preset, base)[key])


@pytest.mark.parametrize(("preset", "base", "key", "value", "metric", "replaced"), NUMERIC, ids=_ids(NUMERIC))
def test_a_numeric_flip_changes_the_losses_of_the_same_program(batch, preset, base, key, value, metric, replaced):
    check_flip(batch, preset, base, key, value, metric, replaced)


@pytest.mark.parametrize(("preset", "base", "key", "value", "metric", "replaced"), STRUCTURAL,
                         ids=_ids(STRUCTURAL))
def test_a_structural_flip_changes_the_program(batch, preset, base, key, value, metric, replaced):
    programs = []
    for overrides in (base, {**base, key: value}):
        _, agent, state = agent_and_state(preset, overrides, **replaced)
        programs.append(str(jax.make_jaxpr(agent.update)(state, batch, jax.random.key(11))))
    assert programs[0] != programs[1]


@pytest.mark.slow  # two compilations each (~30 s of CPU for CRR's)
@pytest.mark.parametrize(("preset", "base", "key", "value", "metric", "replaced"), STRUCTURAL,
                         ids=_ids(STRUCTURAL))
def test_a_structural_flip_changes_the_losses(batch, preset, base, key, value, metric, replaced):
    check_flip(batch, preset, base, key, value, metric, replaced)


@pytest.mark.slow  # two compilations of CRR+
def test_the_learned_log_std_affine_starts_at_the_fixed_offset_and_then_learns_its_own_step(batch):
    # m = 1, o = -1 at the start give the fixed offset's log-std, so the losses agree; the program differs
    # (two more parameters, each with its own Adam step)
    fixed = metrics_of("crr_plus", {"policy_log_std_affine": False}, batch, {})
    learned = metrics_of("crr_plus", {}, batch, {})
    np.testing.assert_allclose(learned["actor_loss"], fixed["actor_loss"], rtol=1e-6)
    _, agent, state = agent_and_state("crr_plus")
    _, _, plain_state = agent_and_state("crr_plus", {"policy_log_std_affine": False})
    assert {"log_std_multiplier", "log_std_offset"} <= set(state.policy.params)
    assert not {"log_std_multiplier", "log_std_offset"} & set(plain_state.policy.params)
    after, _ = agent.update(state, batch, jax.random.key(11))
    assert float(after.policy.params["log_std_offset"]) != -1.0


@pytest.mark.parametrize(("key", "values", "labels"), [
    ("policy_activation", ("same", "relu", "elu"), ("act-shared", "relu-policy", "elu-policy")),
    ("policy_log_std_affine", (True, False), ("LSA", "non-LSA")),
    ("policy_log_std_offset", (-1.0, 0.0), ("lso=-1", "lso=0")),
    ("policy_log_std_max", (0.0, 2.0), ("lsmax=0", "lsmax=2")),
    ("nonts_clip_train", (True, False), ("clip-train", "non-clip-train")),
    ("crr.critic_loss", ("mse", "expectile"), ("Q-mse", "Q-expectile")),
    ("crr.critic_expectile", (0.3, 0.7), ("Qexp=0.3", "Qexp=0.7")),
    ("sac.backup", ("sample", "max"), ("backup=sample", "backup=max")),
    ("sac.backup_samples", (10,), ("backup_n=10",)),
    ("sac.backup_entropy", (True, False), ("BE", "non-BE")),
    ("reward_norm", (True, False, "d4rl"), ("RN", "non-RN", "RN-D4RL")),
    ("obs_norm", (True, False), ("obs-norm", "non-obs-norm")),
    ("bc.top", ("episodes", "transitions"), ("top-episodes", "top-transitions")),
])
def test_reports_label_each_value(key, values, labels):
    assert tuple(CHOICES[key].label(value) for value in values) == labels

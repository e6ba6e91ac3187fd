"""A property of the planner: every variant `ablate plan` accepts (baseline, ablations, grid points, zip rows)
is a configuration the registry itself would resolve, and builds an agent; none fails only in the worker."""

from __future__ import annotations

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from ablate.errors import UserError
from ablate.plan import build_plan
from agents import hyperparameters, make_agent
from agents.choices import ALGOS, CHOICES, choices_for, resolve_algo
from agents.presets import PRESETS

TRAIN = {"steps": 200, "eval_every": 100, "eval_episodes": 2, "running_window": 1}


def values_of(key: str) -> st.SearchStrategy:
    """Values the registry allows for `key` (its set, or its range, a bounded part of an open one)."""
    choice = CHOICES[key]
    if choice.values is not None:
        return st.sampled_from(choice.values)
    if choice.kind is bool:
        return st.booleans()
    if choice.kind is list:
        return st.lists(st.integers(1, 48), min_size=1, max_size=3)
    low = choice.low if choice.low is not None else -5.0
    high = choice.high if choice.high is not None else low + 5.0
    if choice.kind is int:
        return st.integers(int(low) + (1 if choice.open_low else 0), min(int(high), int(low) + 64))
    near_the_ends = [low + 0.01 * (high - low), (low + high) / 2, high - 0.01 * (high - low)]
    return st.sampled_from(near_the_ends) | st.floats(low, high, exclude_min=choice.open_low,
                                                      exclude_max=choice.open_high, allow_nan=False)


def changes(algo: str, min_size: int = 1) -> st.SearchStrategy:
    # the algorithm's own choices half the time: the rules that tie choices together are mostly among those
    own = st.sampled_from(sorted(key for key in choices_for(algo) if key.startswith(f"{algo}.")) or ["init"])
    keys = own | st.sampled_from(sorted(choices_for(algo)))
    pairs = keys.flatmap(lambda key: st.tuples(st.just(key), values_of(key)))
    return st.lists(pairs, min_size=min_size, max_size=3).map(dict)


@st.composite
def sweeps(draw, algo: str) -> dict:
    preset = draw(st.sampled_from(sorted(name for name, p in PRESETS.items() if p.algo == algo)))
    sweep = {"name": "p", "algo": algo, "baseline": {"preset": preset, **draw(changes(algo, min_size=0))},
             "ablations": draw(st.lists(changes(algo), max_size=3)),
             "datasets": ["dmc:cartpole-swingup/medium"], "seeds": 1, "train": TRAIN}
    keys = sorted(choices_for(algo))
    if draw(st.booleans()):
        key = draw(st.sampled_from(keys))
        sweep["grid"] = {key: draw(st.lists(values_of(key), min_size=1, max_size=2, unique_by=repr))}
    if draw(st.booleans()):
        length = draw(st.integers(1, 2))
        zipped = draw(st.lists(st.sampled_from(keys), min_size=1, max_size=2, unique=True))
        sweep["zip"] = {key: draw(st.lists(values_of(key), min_size=length, max_size=length)) for key in zipped}
    return sweep


@pytest.mark.parametrize("algo", ALGOS)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_variant_plan_accepts_resolves_again_and_builds_an_agent(algo, data):
    sweep = data.draw(sweeps(algo))
    try:
        plan = build_plan(yaml.safe_dump(sweep, sort_keys=False), "p.yaml")
    except UserError:
        event("refused")
        return  # refused with one line: nothing reaches a worker
    event(f"accepted, {len(plan.variants)} variants")
    for variant in plan.variants:
        choices = {key: value for key, value in variant.choices.items() if key != "algo"}
        assert resolve_algo(variant.algo, choices) == variant.choices  # the registry's rules hold
        agent = make_agent(variant.choices, 5, 1)
        assert agent.hp_names == tuple(sorted(hyperparameters(variant.choices, TRAIN["steps"])))

"""Expansion of a sweep file into jobs: variants, labels, complete configurations and their hashes."""

import hashlib
import itertools
import json

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ablate.errors import UserError
from ablate.plan import TrainSettings, build_plan, canonical_json, config_hash
from agents.choices import choices_for
from agents.presets import resolve

DATASET = "dmc:cartpole-swingup/medium-replay"
TRAIN = {"steps": 1000, "eval_every": 500, "eval_episodes": 2, "running_window": 2}


def plan_of(**fields):
    sweep = {"name": "t", "datasets": [DATASET], "seeds": 1, "train": TRAIN, **fields}
    return build_plan(yaml.safe_dump(sweep, sort_keys=False), "t.yaml")


def test_a_job_config_is_complete_and_its_hash_is_sha256_of_canonical_json():
    plan = plan_of(algo="crr", baseline="crr_plus", seeds=[7])
    (job,) = plan.jobs
    assert job.config == {**resolve("crr_plus"), "dataset": DATASET, "seed": 7,
                          "train": {"steps": 1000, "eval_every": 500, "eval_episodes": 2}}
    assert set(job.config) == {"algo", *choices_for("crr"), "dataset", "seed", "train"}
    text = json.dumps(job.config, sort_keys=True, separators=(",", ":"))
    assert job.config_hash == hashlib.sha256(text.encode()).hexdigest() == config_hash(job.config)
    assert canonical_json(dict(reversed(list(job.config.items())))) == text
    assert (job.variant, job.algo, job.dataset, job.seed, job.total_steps) == ("crr_plus", "crr", DATASET, 7, 1000)


def test_labels_come_from_the_registry_joined_with_plus_and_an_explicit_label_wins():
    plan = plan_of(algo="crr", baseline="crr_plus", ablations=[
        {"double_q": False}, {"init": "ort-1.41"}, {"policy_lr": 3e-4}, {"layer_norm": False, "adv_norm": True},
        {"double_q": False, "layer_norm": False, "label": "CRR"}])
    assert [v.label for v in plan.variants] == ["crr_plus", "non-DQ", "ORT-1.41", "lr=3e-4", "non-LN+AN", "CRR"]
    crr_like = plan.variants[-1]
    assert crr_like.choices == resolve("crr")  # CRR+ without DQ and LN is the crr preset
    assert dict(crr_like.changes) == {"crr.double_q": False, "layer_norm": False}


def test_names_are_not_part_of_the_hash_so_the_same_run_in_two_sweeps_is_one_job():
    a = plan_of(name="a", algo="crr", baseline="crr_plus", tags=["x"])
    b = plan_of(name="b", algo=["crr_plus", "iql"], description="other", tags=["y"])
    c = plan_of(name="c", baseline={"preset": "crr", "double_q": True, "layer_norm": True, "label": "mine"})
    assert a.jobs[0].config_hash == b.jobs[0].config_hash == c.jobs[0].config_hash
    assert c.jobs[0].variant == "mine"


def test_running_window_is_a_report_setting_not_part_of_a_job():
    a = plan_of(algo="iql", train={**TRAIN, "running_window": 1})
    b = plan_of(algo="iql", train={**TRAIN, "running_window": 2})
    c = plan_of(algo="iql", train={**TRAIN, "eval_episodes": 3})
    assert a.jobs[0].config_hash == b.jobs[0].config_hash != c.jobs[0].config_hash


def test_train_defaults_are_the_papers():
    assert TrainSettings().model_dump() == {"steps": 1_200_000, "eval_every": 10_000, "eval_episodes": 100,
                                            "running_window": 10}
    assert plan_of(algo="bc", train={}).jobs[0].config["train"] == {
        "steps": 1_200_000, "eval_every": 10_000, "eval_episodes": 100}


def test_short_and_full_keys_mean_the_same_choice():
    short = plan_of(algo="crr", ablations=[{"double_q": True}])
    full = plan_of(algo="crr", ablations=[{"crr.double_q": True}])
    assert [j.config_hash for j in short.jobs] == [j.config_hash for j in full.jobs]


def test_baseline_defaults_to_the_preset_named_after_the_algorithm():
    plan = plan_of(algo="cql")
    assert plan.variants[0].label == "cql" and plan.variants[0].choices == resolve("cql")
    plan = plan_of(baseline="cql_plus")
    assert plan.variants[0].algo == "cql"


def test_a_benchmark_makes_each_preset_a_variant_and_applies_ablations_to_each():
    plan = plan_of(algo=["crr_plus", "cql_plus"], ablations=[{"init": "ort-1.41"}], seeds=2)
    assert [v.label for v in plan.variants] == ["crr_plus", "cql_plus", "crr_plus/ORT-1.41", "cql_plus/ORT-1.41"]
    assert len(plan.jobs) == 8
    assert [v.choices for v in plan.variants[:2]] == [resolve("crr_plus"), resolve("cql_plus")]


def test_jobs_are_seed_major_so_early_results_cover_every_variant():
    plan = plan_of(algo="crr", ablations=[{"double_q": True}], seeds=2,
                   datasets=[DATASET, "gym:hopper/medium"])
    assert [(j.seed, j.dataset, j.variant) for j in plan.jobs][:4] == [
        (0, DATASET, "crr"), (0, DATASET, "DQ"), (0, "gym:hopper/medium", "crr"), (0, "gym:hopper/medium", "DQ")]


def test_datasets_are_stored_by_their_canonical_names():
    plan = plan_of(algo="bc", datasets=["gym:hopper/medium", "rlu:/data/shards#cheetah-run"])
    assert plan.datasets == ("gym:hopper/medium", "rlu:/data/shards#cheetah-run")


def test_grid_points_that_reproduce_the_baseline_are_planned_once_and_noted():
    plan = plan_of(algo="iql", grid={"expectile": [0.5, 0.7, 0.9]})
    assert [v.label for v in plan.variants] == ["iql", "exp=0.5", "exp=0.9"]
    assert plan.notes == ("grid point exp=0.7 is iql, planned once",)


def test_grid_times_zip_times_datasets_times_seeds():
    plan = plan_of(algo="crr", baseline="crr_plus", seeds=3, datasets=[DATASET, "gym:hopper/medium"],
                   grid={"beta": [0.5, 2.0], "activation": ["relu", "elu"]},
                   zip={"policy_lr": [3e-4, 1e-3], "n_samples": [10, 20]})
    assert len(plan.variants) == 1 + 2 * 2 * 2
    assert len(plan.jobs) == len(plan.variants) * 2 * 3
    assert "beta=0.5+relu+lr=3e-4+N=10" in {v.label for v in plan.variants}
    assert "beta=0.5+relu+lr=3e-4+N=20" not in {v.label for v in plan.variants}  # zip pairs, never crosses


def test_exclude_drops_matching_jobs_by_choice_dataset_and_variant():
    plan = plan_of(algo="crr", seeds=2, datasets=[DATASET, "gym:hopper/medium"],
                   ablations=[{"double_q": True}, {"layer_norm": True}],
                   exclude=[{"layer_norm": True, "dataset": "gym:hopper/medium"}, {"variant": "DQ", "seed": 1}])
    kept = {(j.variant, j.dataset, j.seed) for j in plan.jobs}
    assert len(kept) == 3 * 2 * 2 - 2 - 2
    assert ("LN", "gym:hopper/medium", 0) not in kept and ("DQ", DATASET, 1) not in kept
    assert ("LN", DATASET, 0) in kept


def test_exclude_by_a_choice_matches_only_algorithms_it_applies_to():
    plan = plan_of(algo=["crr_plus", "iql"], exclude=[{"expectile": 0.7}])
    assert [j.variant for j in plan.jobs] == ["crr_plus"]


# --- properties ------------------------------------------------------------------------------------------

# CRR choices with candidate values; the crr_plus baseline's value is the first of each.
POOLS = {
    "policy_lr": [1e-4, 3e-4, 1e-3, 3e-5],
    "beta": [1.0, 0.5, 2.0],
    "n_samples": [50, 4, 10],
    "activation": ["relu", "elu"],
    "init": ["lecun", "ort-1.41", "ort-0.01"],
}
BASE = {key: values[0] for key, values in POOLS.items()}


@st.composite
def sweeps(draw):
    keys = draw(st.permutations(list(POOLS)))
    n_grid = draw(st.integers(0, 3))
    n_zip = draw(st.integers(0, min(2, len(keys) - n_grid)))
    grid = {k: draw(st.lists(st.sampled_from(POOLS[k]), min_size=1, max_size=len(POOLS[k]), unique=True))
            for k in keys[:n_grid]}
    zip_keys = keys[n_grid:n_grid + n_zip]
    rows = draw(st.lists(st.tuples(*(st.sampled_from(POOLS[k]) for k in zip_keys)), min_size=1, max_size=3,
                         unique=True)) if zip_keys else []
    zipped = {k: [row[i] for row in rows] for i, k in enumerate(zip_keys)}
    axes = list(grid) + zip_keys
    rules = draw(st.lists(st.dictionaries(st.sampled_from(axes), st.sampled_from([v for k in axes for v in POOLS[k]]),
                                          min_size=1, max_size=2), max_size=2)) if axes else []
    rules = [{k: v for k, v in rule.items() if v in POOLS[k]} for rule in rules]
    rules = [rule for rule in rules if rule]
    return grid, zipped, rules, draw(st.integers(1, 2)), draw(st.integers(1, 2))


def expected_jobs(grid, zipped, rules, n_datasets, n_seeds):
    """A brute-force oracle: the points as plain dicts, the baseline among them at most once."""
    rows = list(zip(*zipped.values(), strict=True)) if zipped else [()]
    points = [BASE]
    for values in itertools.product(*grid.values()):
        for row in rows:
            point = {**BASE, **dict(zip(list(grid) + list(zipped), values + row, strict=True))}
            if point not in points:
                points.append(point)
    hits = [sum(all(p[k] == v for k, v in rule.items()) for p in points) for rule in rules]
    kept = [p for p in points if not any(all(p[k] == v for k, v in rule.items()) for rule in rules)]
    return len(kept) * n_datasets * n_seeds, len(points), hits


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sweeps())
def test_grid_zip_exclude_counts_are_right_and_labels_unique(case):
    grid, zipped, rules, n_datasets, n_seeds = case
    datasets = [DATASET, "gym:hopper/medium"][:n_datasets]
    n_jobs, n_variants, hits = expected_jobs(grid, zipped, rules, n_datasets, n_seeds)
    fields = dict(algo="crr", baseline="crr_plus", grid=grid, zip=zipped, exclude=rules,
                  datasets=datasets, seeds=n_seeds)
    if 0 in hits or n_jobs == 0:
        with pytest.raises(UserError, match="matches no job|removes every job"):
            plan_of(**fields)
        return
    plan = plan_of(**fields)
    labels = [v.label for v in plan.variants]
    assert len(plan.variants) == n_variants
    assert len(plan.jobs) == n_jobs
    assert len(set(labels)) == len(labels)
    assert len({j.config_hash for j in plan.jobs}) == len(plan.jobs)
    assert {j.variant for j in plan.jobs} <= set(labels)


@settings(max_examples=40, deadline=None)
@given(st.permutations(["name", "algo", "baseline", "ablations", "datasets", "seeds", "train"]),
       st.permutations([DATASET, "gym:hopper/medium", "dmc:cheetah-run/expert"]))
def test_the_order_things_are_written_in_changes_no_hash(order, datasets):
    sweep = {"name": "t", "algo": "crr", "baseline": "crr_plus", "seeds": 2, "train": TRAIN,
             "ablations": [{"double_q": False, "init": "ort-0.01"}], "datasets": list(datasets)}
    text = yaml.safe_dump({key: sweep[key] for key in order}, sort_keys=False)
    reference = plan_of(algo="crr", baseline="crr_plus", seeds=2, datasets=[DATASET, "gym:hopper/medium",
                        "dmc:cheetah-run/expert"], ablations=[{"init": "ort-0.01", "double_q": False}])
    assert {(j.config_hash, j.dataset, j.seed) for j in build_plan(text, "t.yaml").jobs} == {
        (j.config_hash, j.dataset, j.seed) for j in reference.jobs}

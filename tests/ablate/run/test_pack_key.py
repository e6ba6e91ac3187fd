"""Which jobs share a pack, where a pool's workers run, and --pack's values: plain Python, no JAX."""

from __future__ import annotations

import pytest

from ablate.cli.run import parse_pack
from ablate.devices import Placement, device_note, placements, visible_gpus
from ablate.errors import UserError
from ablate.pack.key import evaluation_env, pack_key
from ablate.plan.expand import job_config
from ablate.pool import Pool, PoolOptions
from agents.presets import resolve

TRAIN = {"steps": 1000, "eval_every": 100, "eval_episodes": 5}


def config(preset="iql", dataset="d4rl:/data/hopper-medium-v2.hdf5", seed=0, train=None, **choices):
    return job_config(resolve(preset, {"hidden_dims": [32, 32], **choices}), dataset, seed, train or TRAIN)


def test_seeds_numbers_data_choices_and_datasets_of_one_env_share_a_key():
    base = pack_key(config())
    assert base is not None
    assert pack_key(config(seed=3)) == base
    assert pack_key(config(**{"iql.expectile": 0.9, "policy_lr": 1e-4})) == base
    assert pack_key(config(reward_norm=False)) == base  # a data-side choice: the data differs, not the program
    assert pack_key(config(dataset="d4rl:/other/hopper-expert-v2.hdf5")) == base
    assert pack_key(config(dataset="gym:hopper/medium-replay")) == base  # made data of the same env


@pytest.mark.parametrize("changes", [
    {"preset": "td3_bc"}, {"layer_norm": True}, {"hidden_dims": [64, 64]},
    {"dataset": "d4rl:/data/walker2d-medium-v2.hdf5"}, {"dataset": "dmc:hopper-hop/medium"},
    {"train": {**TRAIN, "steps": 2000}}, {"train": {**TRAIN, "eval_every": 200}},
    {"train": {**TRAIN, "eval_episodes": 10}}])
def test_another_program_env_or_schedule_is_another_key(changes):
    assert pack_key(config(**changes)) != pack_key(config())


def test_a_job_whose_last_chunk_is_shorter_or_that_cannot_be_read_packs_with_nothing():
    assert pack_key(config(train={**TRAIN, "steps": 1050})) is None
    assert pack_key({"algo": "iql", "dataset": "d4rl:x"}) is None


def test_a_dataset_name_says_its_env_where_it_can():
    assert evaluation_env("gym:hopper/medium") == "gym:Hopper-v5"
    assert evaluation_env("dmc:cheetah-run/medium-replay") == "dmc:cheetah-run"
    assert evaluation_env("d4rl:/x/halfcheetah-random-v2.hdf5") == "gym:HalfCheetah-v5"
    assert evaluation_env("rlu:/shards#walker-walk") == "dmc:walker-walk"
    assert evaluation_env("minari:mujoco/hopper/expert-v0") is None  # its env is in its files
    minari = config(dataset="minari:mujoco/hopper/expert-v0")
    assert pack_key(minari) is not None and pack_key(minari) != pack_key(config(dataset="minari:mujoco/hopper/simple-v0"))


def test_workers_go_round_robin_on_the_gpus_with_an_equal_share_of_each_ones_memory():
    assert placements(2, []) == [Placement(), Placement()]
    placed = placements(5, ["3", "5"])
    assert [p.gpu for p in placed] == ["3", "5", "3", "5", "3"]
    assert [p.sharing for p in placed] == [3, 2, 3, 2, 3]
    assert placed[0].environment() == {"CUDA_VISIBLE_DEVICES": "3", "XLA_PYTHON_CLIENT_MEM_FRACTION": "0.300"}
    assert placed[1].environment()["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.450"
    assert Placement().environment() == {}


def test_the_visible_gpus_are_cudas_list_the_schedulers_share_or_none_when_jax_is_kept_on_the_cpu():
    assert visible_gpus({"CUDA_VISIBLE_DEVICES": "2,7"}) == ["2", "7"]
    assert visible_gpus({"CUDA_VISIBLE_DEVICES": ""}) == []
    assert visible_gpus({"CUDA_VISIBLE_DEVICES": "1,-1,2"}) == ["1"]  # CUDA stops at the first invalid id
    assert visible_gpus({"CUDA_VISIBLE_DEVICES": "0", "JAX_PLATFORMS": "cpu"}) == []
    assert visible_gpus({"CUDA_VISIBLE_DEVICES": "0", "JAX_PLATFORMS": "cuda,cpu"}) == ["0"]
    assert "JAX does not see" in device_note("cpu", {"CUDA_VISIBLE_DEVICES": "4"})
    assert device_note("cpu", {}) == ""
    assert device_note("gpu 4: NVIDIA H100", {"XLA_PYTHON_CLIENT_MEM_FRACTION": "0.45"}) == " (45% of its memory)"


def test_a_pool_on_two_gpus_starts_each_worker_on_its_gpu_with_pack_passed_on(sqlite_url, tmp_path):
    from db import open_store

    with open_store(sqlite_url) as store:
        pool = Pool(sqlite_url, store, PoolOptions(workers=3, pack=8, gpus=["0", "1"], log_dir=tmp_path))
        assert [slot.placement.environment()["CUDA_VISIBLE_DEVICES"] for slot in pool.slots] == ["0", "1", "0"]
        assert pool.placement_text() == " placed on 2 GPUs (GPU 0: 2, GPU 1: 1)"
        command = pool._command(pool.slots[0])
        assert command[command.index("--pack") + 1] == "8"
        cpu_pool = Pool(sqlite_url, store, PoolOptions(workers=2, gpus=[], log_dir=tmp_path))
        assert cpu_pool.placement_text() == "" and "--pack" not in cpu_pool._command(cpu_pool.slots[0])


@pytest.mark.parametrize("text", ["0", "-1", "two", "1.5", "100000", ""])
def test_pack_takes_a_count_or_auto(text):
    assert parse_pack("auto") == "auto" and parse_pack("16") == 16
    with pytest.raises(UserError, match="--pack"):
        parse_pack(text)

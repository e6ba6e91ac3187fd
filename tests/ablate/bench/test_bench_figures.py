"""The bench harness itself: goals, figures, repeated timing, the printed line, the JSON it saves, skipped
suites, and the pack suite's arithmetic (run here on the CPU at a tiny size)."""

import json
import sys
import types

import pytest

from ablate.bench import Figure, Skipped, figure, meets, time_repeated
from ablate.bench.runner import format_figure, run_suites
from tests.clocks import ScriptedClock


@pytest.mark.parametrize("value, goal, expected", [
    (0.75, ">= 0.75", True), (0.7499, ">= 0.75", False), (1.0, "> 1", False), (1.01, "> 1", True),
    (2.0, "<= 2", True), (2.01, "<= 2", False), (2.9, "< 3 s", True), (3.0, "< 3", False), (5.0, "", None),
])
def test_meets_reads_the_goal_operator_and_bound(value, goal, expected):
    assert meets(value, goal) is expected


def test_a_goal_without_an_operator_is_an_error_not_a_pass():
    with pytest.raises(ValueError, match="not of the form"):
        meets(1.0, "about 2")


def test_figure_judges_its_goal_and_its_json_says_pass():
    short = figure("agents", "x.roofline_share", 0.5, "", ">= 0.75", low=0.4, high=0.55)
    assert short.passed is False
    row = short.as_json()
    assert row == {"bench": "agents", "figure": "x.roofline_share", "value": 0.5, "unit": "", "goal": ">= 0.75",
                   "pass": False, "low": 0.4, "high": 0.55}
    assert figure("agents", "info", 3, "s").passed is None


def test_a_figure_of_numpy_scalars_is_written_as_json():
    """A suite's rows may hold numpy scalars; their comparison is a numpy bool, which json cannot write
    (an `ablate bench agents --json` run lost every figure to it after 19 minutes)."""
    import numpy as np

    fig = figure("agents", "td3_bc.roofline_share", np.float32(0.8), "", ">= 0.75", low=np.float64(0.7),
                 high=np.float32(0.8))
    row = json.loads(json.dumps(fig.as_json()))
    assert row["pass"] is True and row["value"] == pytest.approx(0.8) and row["low"] == pytest.approx(0.7)


def test_time_repeated_discards_the_warmup_and_reports_median_min_max(monkeypatch):
    import ablate.bench as bench

    clock = ScriptedClock()
    monkeypatch.setattr(bench, "time", clock)
    durations = iter([0.05, 0.01, 0.03, 0.02])  # the first is the warm-up
    timing = time_repeated(lambda: clock.run(next(durations)), repeats=3, warmup=1)
    assert timing.samples == pytest.approx((0.01, 0.03, 0.02))
    assert (timing.median, timing.low, timing.high) == pytest.approx((0.02, 0.01, 0.03))


def test_the_printed_line_shows_value_spread_goal_and_verdict():
    line = format_figure(Figure("store", "claim_p50", 0.000512, "ms", "< 5", True, 0.0004, 0.0007))
    assert line.startswith("store.claim_p50") and "5.120e-04" in line and "[4.000e-04 .. 7.000e-04]" in line
    assert line.rstrip().endswith("goal < 5       PASS")
    assert format_figure(figure("a", "b", 1234.5678, "steps/s", ">= 2000")).rstrip().endswith("SHORT")
    assert "1,234.568" in format_figure(figure("a", "b", 1234.5678, "steps/s"))


def _fake_suite(monkeypatch, name, run):
    module = types.ModuleType(f"ablate.bench.{name}")
    module.run = run
    monkeypatch.setitem(sys.modules, f"ablate.bench.{name}", module)


def test_run_suites_saves_every_figure_and_says_when_one_fell_short(monkeypatch, tmp_path, capsys):
    _fake_suite(monkeypatch, "fake_pass", lambda quick: [figure("fake_pass", "a", 1.0, "s", "< 2")])
    _fake_suite(monkeypatch, "fake_short", lambda quick: [figure("fake_short", "b", 3.0, "s", "< 2"),
                                                        figure("fake_short", "c", quick, "")])

    def no_gpu(quick):
        raise Skipped("JAX sees no GPU")

    _fake_suite(monkeypatch, "fake_gpu", no_gpu)
    output = tmp_path / "bench" / "results.json"
    failed = run_suites(["fake_pass", "fake_short", "fake_gpu"], quick=True, as_json=True, output=str(output))
    assert failed is True
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["figure"], r["pass"]) for r in lines] == [("a", True), ("b", False), ("c", None)]
    saved = json.loads(output.read_text())
    assert saved["quick"] is True and saved["skipped"] == {"fake_gpu": "JAX sees no GPU"}
    assert [r["figure"] for r in saved["figures"]] == ["a", "b", "c"]
    assert set(saved["suite_seconds"]) == {"fake_pass", "fake_short", "fake_gpu"}
    machine = saved["machine"]
    assert machine["cores"] >= 1 and machine["jax"] and machine["device"].startswith("cpu")
    assert run_suites(["fake_pass"], quick=False, as_json=False, output=None) is False
    assert "skipped" not in capsys.readouterr().out


@pytest.mark.slow
def test_packed_rows_count_k_members_of_steps_each_against_one_job_alone():
    from ablate.bench.agents import random_data
    from ablate.bench.pack import packed_rows

    rows = packed_rows("bc", random_data(512), ks=(1, 3), n_steps=8, repeats=1, min_cpu_share=0.0,
                       goals={3: ">= 8"}, overrides={"hidden_dims": [16], "batch_size": 32})
    named = {name: (value, goal, low, high) for name, value, _, goal, low, high in rows}
    assert set(named) == {"cpu.bc.alone_steps_per_s"} | {
        f"cpu.bc.k{k}.{what}" for k in (1, 3) for what in ("aggregate_steps_per_s", "speedup")}
    single_rate = named["cpu.bc.alone_steps_per_s"][0]
    for k in (1, 3):
        rate, _, worst, best = named[f"cpu.bc.k{k}.aggregate_steps_per_s"]
        assert 0 < worst <= rate == best
        assert named[f"cpu.bc.k{k}.speedup"][0] == pytest.approx(rate / single_rate)  # over the same alone rate
    assert named["cpu.bc.k3.speedup"][1] == ">= 8" and named["cpu.bc.k1.speedup"][1] == ""


def test_the_gpu_suite_is_skipped_where_jax_sees_no_gpu():
    from ablate.bench import gpu

    with pytest.raises(Skipped, match="no GPU"):
        gpu.run(quick=True)


def test_evaluation_rows_give_1000_step_episodes_per_second_of_each_agent():
    import jax

    from ablate.bench.agents import EVAL_ENVS, _PreparedAgent, as_episodes, eval_rows, random_data
    from agents import hyperparameters, make_agent
    from agents.presets import resolve

    config = resolve("bc", {"hidden_dims": [16], "batch_size": 32})
    agent = make_agent(config, 17, 6)
    prepared = _PreparedAgent("bc", agent, agent.init(jax.random.key(0), hyperparameters(config, 10)), 0.0, 1,
                              lambda: None, lambda: None)
    [(name, value, unit, goal, low, high)] = eval_rows([prepared], steps=5, repeats=1)
    assert (name, unit, goal) == ("bc.eval_episodes_per_s", "episodes/s", "")
    assert 0 < low <= value == high
    assert EVAL_ENVS == 25
    episodes = as_episodes(random_data(2500), length=1000)
    assert [int(episodes.episode_ends[i]) for i in (0, 999, 1000, 2499)] == [1000, 1000, 2000, 2500]

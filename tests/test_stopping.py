"""Stopping when done: the config field, the env's rule, and the runner's stop."""

import dataclasses
import json
import os

import jax
import numpy as np
import pytest

import sags_brax
from sags_brax import envs, programs, stopping
from sags_brax.config import Config, ConfigError, from_dict
from sags_brax.rundir import RunDir

FIRST = envs.info("amoeba").stopping.first_check


def test_stop_every_resolves_where_it_was_measured():
    assert Config().stop_every == 5                        # Amoeba, 8 skills, sags
    assert Config(skills=2).stop_every == 0
    assert Config.for_env("planar").stop_every == 0
    assert Config(stop_every=0).stop_every == 0
    assert Config().replace(method="metra").stop_every == 0   # re-resolved with the method
    assert Config(stop_every=3).replace(method="metra").stop_every == 3  # set: kept
    old = Config().to_dict()
    old.pop("stop_every")                                   # a run dir from before the field
    assert from_dict(old).stop_every == 5
    with pytest.raises(ConfigError, match=r"stop_every: env 'planar' has no stopping rule; "
                                          r"allowed: amoeba"):
        Config.for_env("planar", stop_every=5)
    with pytest.raises(ConfigError, match="stop_every"):
        Config(stop_every=-1)


def test_meets_the_bar_by_hand():
    bar = envs.info("amoeba").stopping.bar
    ok = {"goal_hit": 0.98, "goal_end": 0.95, "goal_steps": 40.0, "coverage": 0.75}
    assert stopping.meets(ok, bar)                          # every bound is inclusive
    for k, v in (("goal_hit", 0.97), ("goal_end", 0.94), ("goal_steps", 40.1),
                 ("coverage", 0.7499)):
        assert not stopping.meets({**ok, k: v}, bar), k
    assert not stopping.meets({**ok, "goal_hit": None}, bar)
    assert not stopping.meets({k: v for k, v in ok.items() if k != "coverage"}, bar)


def test_the_rule_is_the_bar_with_a_margin():
    rules = [i.stopping for i in envs.REGISTRY.values() if i.stopping is not None]
    assert rules
    for r in rules:
        bar, rule = r.bar, r.rule
        assert set(rule) == set(bar)
        for k, (op, v) in bar.items():
            assert rule[k][0] == op and (rule[k][1] >= v if op == ">=" else rule[k][1] <= v)


def test_run_stops_at_the_first_passing_check(tmp_path, monkeypatch, tiny_config):
    calls = []

    def fake(agent):  # the bar passes at the second check
        calls.append(agent.config.seed)
        return {"goal_hit": 1.0, "goal_end": 1.0, "goal_steps": 30.0, "coverage": 0.8,
                "passed": len(calls) >= 2}

    monkeypatch.setattr(stopping, "validate", fake)
    out = str(tmp_path / "run")
    cfg = tiny_config(iterations=45, stop_every=2, checkpoint_every=100)
    agent = sags_brax.train(cfg, out, progress=False)
    assert len(calls) == 2                                  # at 30 (the first) and 32
    assert [r["iteration"] for r in agent.metrics] == list(range(1, 33))
    checked = [r["iteration"] for r in agent.metrics if "val_goal_hit" in r]
    assert checked == [30, 32]
    # the stopping iteration is checkpointed and evaluated; the ceiling stays in the config
    assert os.path.basename(RunDir(out).latest()[1]) == "ckpt_00000032.msgpack"
    with open(os.path.join(out, "eval.json")) as fh:
        ev = json.load(fh)
    assert ev["iterations"] == 32 and ev["stopped_early"] is True
    assert ev["env_steps"] == 32 * cfg.num_envs * cfg.episode_length
    assert sags_brax.load(out).config.iterations == 45


def test_checks_start_at_the_first_check():
    every5, never = Config(stop_every=5), Config(stop_every=0)
    assert [i for i in range(1, 51) if stopping.checks_at(every5, i)] == \
        list(range(FIRST, 51, 5)) and FIRST == 30
    assert not any(stopping.checks_at(never, i) for i in range(1, 51))


def _passing_at(need: dict):
    """A stand-in for ``stopping.validate`` that passes member (seed) s from its
    ``need[s]``-th check on (99: never), and the count of checks per seed."""
    calls = dict.fromkeys(need, 0)

    def fake(agent):
        calls[agent.config.seed] += 1
        return {"goal_hit": 1.0, "goal_end": 1.0, "goal_steps": 30.0, "coverage": 0.8,
                "passed": calls[agent.config.seed] >= need[agent.config.seed]}

    return fake, calls


@pytest.mark.slow  # 47 s; test_real_validation_runs_on_a_trained_agent stays fast
def test_sweep_members_stop_where_their_rule_passes(tmp_path, monkeypatch, tiny_config):
    """Each member stops at its own first passing check and keeps that state while the
    others go on; the program ends when the last has stopped or at the ceiling."""
    fake, calls = _passing_at({7: 1, 8: 2, 9: 99})  # seed -> the check that passes
    monkeypatch.setattr(stopping, "validate", fake)
    out = str(tmp_path / "s")
    names, agents = sags_brax.sweep(tiny_config(iterations=36, stop_every=2, seed=7,
                                                checkpoint_every=100),
                                    out, seeds=3, progress=False)
    assert calls == {7: 1, 8: 2, 9: 3}                      # checks at 30, 32, 34
    assert [len(a.metrics) for a in agents] == [30, 32, 36]
    assert [a.eval["iterations"] for a in agents] == [30, 32, 36]
    assert [a.eval["stopped_early"] for a in agents] == [True, True, False]
    assert all(a.config.stop_every == 2 for a in agents)
    # a stopped member is the state it stopped with (its checkpoint there), not the
    # program's last
    for name, agent, it in zip(names, agents, (30, 32, 36), strict=True):
        run = RunDir(os.path.join(out, name))
        assert run.latest()[0] == it
        _, enc = run.load_params(agent.config, agent.env)
        for a, b in zip(jax.tree.leaves(enc), jax.tree.leaves(agent.enc_params), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert not np.allclose(jax.tree.leaves(agents[0].enc_params)[0],
                           jax.tree.leaves(agents[2].enc_params)[0])


def test_fewer_members_go_on_in_a_smaller_program():
    _fewer = programs.fewer
    assert _fewer([0, 5], 8, 1) is None                      # more than one a device going
    assert _fewer([6], 8, 1) == [6]
    assert _fewer([1, 6], 8, 2) == [1, 6]
    assert _fewer([3], 8, 2) == [3, 3]                       # padded to split over 2 devices
    assert _fewer([1, 6, 7], 8, 4) == [1, 6, 7, 7]
    assert _fewer([3], 2, 2) is None                         # no smaller program to go to
    assert _fewer([], 8, 1) is None


@pytest.mark.slow  # 44 s; test_real_validation_runs_on_a_trained_agent stays fast
def test_a_sweep_goes_on_with_its_live_members_alone(tmp_path, monkeypatch, tiny_config):
    """Once a sweep's members still going fit one a device, the program is rebuilt for
    them alone; a member that goes on trains as it would have in the whole program (float
    tolerance: another batch size), and a stopped member keeps its state."""
    def run(out, compact):
        fake, _ = _passing_at({3: 1, 4: 1, 5: 99, 6: 1})  # seed -> the check that passes
        monkeypatch.setattr(stopping, "validate", fake)
        _first_check(monkeypatch, 2)  # checks at 2, 4, 6
        sizes = []
        fewer = programs.fewer

        def spy(*args):
            keep = fewer(*args)
            if keep is not None:
                sizes.append(len(keep))
            return keep

        monkeypatch.setattr(programs, "fewer", spy if compact else lambda *a: None)
        _, agents = sags_brax.sweep(tiny_config(iterations=8, stop_every=2, seed=3,
                                                checkpoint_every=100),
                                    str(out), seeds=4, progress=False, evaluate_at_end=False)
        monkeypatch.undo()
        return agents, sizes

    small, sizes = run(tmp_path / "a", True)
    whole, no_sizes = run(tmp_path / "b", False)
    assert sizes == [1] and no_sizes == []                  # 4 members -> 1 at iteration 2
    assert [len(a.metrics) for a in small] == [2, 2, 8, 2]
    keys = ("log_q", "reward", "q_loss", "encoder_loss", "latent_step")
    for a, b in zip(small, whole, strict=True):
        np.testing.assert_allclose([[r[k] for k in keys] for r in a.metrics],
                                   [[r[k] for k in keys] for r in b.metrics],
                                   rtol=2e-3, atol=2e-3)
        for x, y in zip(jax.tree.leaves(a.enc_params), jax.tree.leaves(b.enc_params),
                        strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=2e-3, atol=2e-3)


def _first_check(monkeypatch, first: int) -> None:
    """Amoeba's stopping rule checked from iteration ``first`` on, for this test."""
    info = envs.REGISTRY["amoeba"]
    monkeypatch.setitem(envs.REGISTRY, "amoeba", dataclasses.replace(
        info, stopping=dataclasses.replace(info.stopping, first_check=first)))


def test_real_validation_runs_on_a_trained_agent(tmp_path, monkeypatch, tiny_config):
    """The check itself on a (barely trained) agent: its metrics are the validation eval
    of the agent at that iteration (recomputed from its checkpoint), the bar is not met
    and the run goes to its ceiling. The check's kernels were compiled by the warm-up's
    eval of the untrained agent (a structure no other test compiles), which the check
    waited for: it traces nothing new, so the loop's clock times no compile."""
    traced = []
    inner = stopping.validate

    def spy(agent):
        before = dict(programs.eval_kernels(agent).traces)
        out = inner(agent)
        traced.append((before, dict(programs.eval_kernels(agent).traces)))
        return out

    monkeypatch.setattr(stopping, "validate", spy)
    cfg = tiny_config(iterations=FIRST + 1, stop_every=FIRST, skills=3)
    out = str(tmp_path / "run")
    agent = sags_brax.train(cfg, out, progress=False, evaluate_at_end=False)
    assert [r["iteration"] for r in agent.metrics] == list(range(1, FIRST + 2))
    [(check_before, check_after)] = traced
    assert check_before == check_after and check_before["plans"] >= 1
    val = agent.metrics[FIRST - 1]
    run = RunDir(out)
    at_check = sags_brax.Agent(cfg, *run.load_params(cfg, agent.env,
                                                     run.checkpoint_path(FIRST)), agent.env)
    again = inner(at_check)
    assert not again.pop("passed")
    assert {k: val[f"val_{k}"] for k in again} == again

"""Stopping when done (issue #11): the config field, the bar, and the runner's stop."""

import json
import os

import jax
import numpy as np
import pytest
from conftest import tiny_config

import sags_brax
from sags_brax import checkpoint, stopping
from sags_brax.config import Config, ConfigError, from_dict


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
    bar = stopping.BARS["amoeba"]
    ok = {"goal_hit": 0.98, "goal_end": 0.95, "goal_steps": 40.0, "coverage": 0.75}
    assert stopping.meets(ok, bar)                          # every bound is inclusive
    for k, v in (("goal_hit", 0.97), ("goal_end", 0.94), ("goal_steps", 40.1),
                 ("coverage", 0.7499)):
        assert not stopping.meets({**ok, k: v}, bar), k
    assert not stopping.meets({**ok, "goal_hit": None}, bar)
    assert not stopping.meets({k: v for k, v in ok.items() if k != "coverage"}, bar)


def test_the_rule_is_the_bar_with_a_margin():
    for env, bar in stopping.BARS.items():
        rule = stopping.RULES[env]
        assert set(rule) == set(bar)
        for k, (op, v) in bar.items():
            assert rule[k][0] == op and (rule[k][1] >= v if op == ">=" else rule[k][1] <= v)


def test_run_stops_at_the_first_passing_check(tmp_path, monkeypatch):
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
    assert os.path.basename(checkpoint.latest_checkpoint(out)) == "ckpt_00000032.msgpack"
    with open(os.path.join(out, "eval.json")) as fh:
        ev = json.load(fh)
    assert ev["iterations"] == 32 and ev["stopped_early"] is True
    assert ev["env_steps"] == 32 * cfg.num_envs * cfg.episode_length
    assert sags_brax.load(out).config.iterations == 45


def test_checks_start_at_the_first_check():
    first = stopping.FIRST_CHECK["amoeba"]
    assert [i for i in range(1, 51) if stopping.checks_at("amoeba", i, 5)] == \
        list(range(first, 51, 5)) and first % 5 == 0
    assert not any(stopping.checks_at("amoeba", i, 0) for i in range(1, 51))


def _passing_at(need: dict):
    """A stand-in for ``stopping.validate`` that passes member (seed) s from its
    ``need[s]``-th check on (99: never), and the count of checks per seed."""
    calls = dict.fromkeys(need, 0)

    def fake(agent):
        calls[agent.config.seed] += 1
        return {"goal_hit": 1.0, "goal_end": 1.0, "goal_steps": 30.0, "coverage": 0.8,
                "passed": calls[agent.config.seed] >= need[agent.config.seed]}

    return fake, calls


def test_sweep_members_stop_where_their_rule_passes(tmp_path, monkeypatch):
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
        ck = checkpoint.latest_checkpoint(os.path.join(out, name))
        assert os.path.basename(ck) == f"ckpt_{it:08d}.msgpack"
        _, enc = checkpoint.restore_params(ck, agent.config)
        for a, b in zip(jax.tree.leaves(enc), jax.tree.leaves(agent.enc_params), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert not np.allclose(jax.tree.leaves(agents[0].enc_params)[0],
                           jax.tree.leaves(agents[2].enc_params)[0])


def test_fewer_members_go_on_in_a_smaller_program():
    from sags_brax.runner import _fewer

    assert _fewer([0, 5], 8, 1) is None                      # more than one a device going
    assert _fewer([6], 8, 1) == [6]
    assert _fewer([1, 6], 8, 2) == [1, 6]
    assert _fewer([3], 8, 2) == [3, 3]                       # padded to split over 2 devices
    assert _fewer([1, 6, 7], 8, 4) == [1, 6, 7, 7]
    assert _fewer([3], 2, 2) is None                         # no smaller program to go to
    assert _fewer([], 8, 1) is None


def test_a_sweep_goes_on_with_its_live_members_alone(tmp_path, monkeypatch):
    """Once a sweep's members still going fit one a device, the program is rebuilt for
    them alone; a member that goes on trains as it would have in the whole program (float
    tolerance: another batch size), and a stopped member keeps its state."""
    from sags_brax import runner

    def run(out, compact):
        fake, _ = _passing_at({3: 1, 4: 1, 5: 99, 6: 1})  # seed -> the check that passes
        monkeypatch.setattr(stopping, "validate", fake)
        monkeypatch.setitem(stopping.FIRST_CHECK, "amoeba", 2)  # checks at 2, 4, 6
        sizes = []
        gather = runner._gather

        def spy(state, places, shardings=None):
            sizes.append(len(places))
            return gather(state, places, shardings)

        monkeypatch.setattr(runner, "_gather", spy)
        if not compact:
            monkeypatch.setattr(runner, "_fewer", lambda *a: None)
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


def test_real_validation_runs_on_a_trained_agent(tmp_path):
    """The check itself on a (barely trained) agent: metrics logged, bar not met, the run
    goes to its ceiling."""
    first = stopping.FIRST_CHECK["amoeba"]
    cfg = tiny_config(iterations=first + 1, stop_every=first)
    agent = sags_brax.train(cfg, None, progress=False, evaluate_at_end=False)
    assert [r["iteration"] for r in agent.metrics] == list(range(1, first + 2))
    val = agent.metrics[first - 1]
    assert 0.0 <= val["val_goal_hit"] <= 1.0 and 0.0 <= val["val_coverage"] <= 1.0
    assert 1.0 <= val["val_goal_steps"] <= 400.0


def test_the_eval_kernels_are_compiled_while_training():
    """The warm-up thread (runner._warm_eval) fills the jit caches the checks and the final
    eval use: both plan kernels (goals, tours) and the rollouts, for the run's structure."""
    import jax

    from sags_brax import batched
    from sags_brax.agent import Agent
    from sags_brax.agents import make_learner
    from sags_brax.runner import _warm_eval
    from sags_brax.train import init_networks, make_env, make_networks

    cfg = tiny_config(skills=3)  # a structure no other test compiles
    env = make_env(cfg)
    state, ep, _ = init_networks(make_networks(cfg, env), env.spec, jax.random.PRNGKey(0))
    initial = (make_learner(cfg, env).policy_params(state), ep)
    _warm_eval(cfg, env, initial).join(timeout=600)
    k = batched.kernels(Agent(cfg, *initial, env))
    assert k.traces["plans"] == 2 and k.traces["rollouts"] >= 1

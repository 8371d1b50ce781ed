"""One run's step on two devices (sags_brax.overlap): the encoder's updates beside the
policy's give bitwise the run of the one-program step."""

import json
import os
import subprocess
import sys

import pytest
from conftest import tiny_config

from sags_brax import overlap

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

TWO_DEVICES = """
import json, os, sys
import jax, numpy as np
import sags_brax
from sags_brax import compile_cache
compile_cache.enable()  # the test session's cache, $SAGS_BRAX_CACHE
from sags_brax import overlap
from sags_brax.runner import train
from sags_brax.train import make_train

assert len(jax.devices()) == 2
cfg = sags_brax.Config(**json.loads(sys.argv[1]))

# the step's parts by hand: every leaf of the state and every metric, bitwise
init, step = make_train(cfg)
one_step, two_step = jax.jit(step), overlap.make_step(step.phases, jax.eval_shape(
    init, jax.random.PRNGKey(0)))
a = b = jax.jit(init)(jax.random.PRNGKey(0))
same, placed = [], set()
for _ in range(3):
    a, ma = one_step(a)
    b, mb = two_step(b)
    same.append(list(ma) == list(mb) and all(
        np.array_equal(x, y) for x, y in zip(jax.tree.leaves((a, ma)), jax.tree.leaves((b, mb)))))
    placed |= {d.id for x in jax.tree.leaves(b) for d in x.devices()}

# the runner takes it for a single run, and its log is the one-program run's
used = []
make = overlap.make_step
overlap.make_step = lambda *x, **k: used.append(1) or make(*x, **k)
two = train(cfg, sys.argv[2], progress=False, evaluate_at_end=False)
used_by_two = len(used)
# and a resumed run goes on to the same numbers
train(cfg.replace(iterations=2), sys.argv[4], progress=False, evaluate_at_end=False)
resumed = train(None, sys.argv[4], resume=True, iterations=3, progress=False,
                evaluate_at_end=False)
os.environ["SAGS_BRAX_OVERLAP"] = "0"
one = train(cfg, sys.argv[3], progress=False, evaluate_at_end=False)
drop = lambda log: [{k: v for k, v in r.items() if k not in ("wall_time", "sps")} for r in log]
print(json.dumps({"same": same, "placed": sorted(placed), "used": [used_by_two, len(used)],
                  "logs_equal": drop(one.metrics) == drop(two.metrics),
                  "resumed_equal": drop(resumed.metrics) == drop(two.metrics),
                  "params_equal": all(np.array_equal(x, y) for x, y in zip(
                      jax.tree.leaves((one.policy_params, one.enc_params)),
                      jax.tree.leaves((two.policy_params, two.enc_params))))}))
"""


def test_two_devices_give_the_one_program_run_bitwise(tmp_path):
    cfg = {k: v for k, v in tiny_config(iterations=3).to_dict().items()
           if k in ("skills", "iterations", "num_envs", "episode_length", "buffer_size",
                    "q_updates", "batch_size", "encoder_batch_size", "checkpoint_every")}
    env = {**os.environ, "XLA_FLAGS": (os.environ.get("XLA_FLAGS", "")
                                       + " --xla_force_host_platform_device_count=2").strip()}
    env.pop(overlap.ENV_OFF, None)
    res = subprocess.run([sys.executable, "-c", TWO_DEVICES, json.dumps(cfg),
                          str(tmp_path / "two"), str(tmp_path / "one"),
                          str(tmp_path / "resumed")],
                         env=env, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["same"] == [True, True, True]
    assert out["placed"] == [0]  # the state lives on device 0 between steps
    assert out["used"] == [1, 3]  # once a run: the short one and its resume too, not the off one
    assert out["logs_equal"] and out["params_equal"] and out["resumed_equal"]


@pytest.mark.parametrize("changes, devices, available, expected", [
    ({}, None, 2, True),
    ({}, None, 1, False),                    # no second device
    ({}, 1, 2, False),                       # one device asked for
    ({}, 2, 2, False),                       # data parallel over both instead
    ({"encoder_epochs": 0}, None, 2, False),  # no encoder updates to put beside
    ({"env": "ant"}, None, 2, False),        # suite envs: one program (not measured)
])
def test_when_a_run_takes_two_devices(changes, devices, available, expected, monkeypatch):
    monkeypatch.delenv(overlap.ENV_OFF, raising=False)
    assert overlap.usable(tiny_config(**changes), devices, available) is expected
    monkeypatch.setenv(overlap.ENV_OFF, "0")
    assert overlap.usable(tiny_config(**changes), devices, available) is False


def test_programs_loaded_whole_trace_nothing():
    """With ``key_args`` (the runner's: init's arguments), ``make_step`` traces its
    programs' arguments only when a program compiles, once for all four; a warm run whose
    programs load from the cache traces none."""
    import jax

    from sags_brax.train import make_train

    init, step = make_train(tiny_config())
    traced = []

    def like():
        traced.append(1)
        return jax.eval_shape(init, jax.random.PRNGKey(0))

    dev = jax.devices()[0]
    key_args = (jax.random.PRNGKey(0),)
    asked = {}

    def loaded(fn, args, name, donate, options, key_args):  # a program from disk
        asked[name] = key_args
        return (name,)

    overlap.make_step(step.phases, like, loaded, devices=(dev, dev), key_args=key_args)
    assert traced == [] and sorted(asked) == ["step-collect", "step-draw", "step-enc", "step-q"]
    assert all(a is key_args for a in asked.values())

    shapes = {}

    def compiling(fn, args, name, donate, options, key_args):
        shapes[name] = jax.tree.leaves(args())
        return (name,)

    overlap.make_step(step.phases, like, compiling, devices=(dev, dev), key_args=key_args)
    assert traced == [1] and len(shapes) == 4
    assert [x.shape for x in shapes["step-draw"]] == [(2,)]  # the state's key
    # without key_args, the arguments themselves (traced as before)
    kinds = set()
    overlap.make_step(step.phases, like, lambda fn, args, *_: kinds.add(type(args)) or (),
                      devices=(dev, dev))
    assert traced == [1, 1] and kinds == {tuple}

"""Data parallel over devices and hosts (sags_brax.parallel): two host devices, and two
processes on loopback, train to one device's result within float tolerance."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import sags_brax
from sags_brax.cli import main
from sags_brax.parallel import ParallelError, make_mesh

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS = ("log_q", "reward", "q_loss", "encoder_loss", "latent_step")
TINY = dict(iterations=3, num_envs=8, episode_length=50, buffer_size=800, q_updates=10,
            batch_size=32, encoder_batch_size=50)

TWO_DEVICES = """
import json, sys
import jax, numpy as np
import sags_brax
from sags_brax.programs import enable_cache
enable_cache()  # the test session's cache, $SAGS_BRAX_CACHE
from sags_brax.parallel import make_mesh, state_shardings
from sags_brax.runner import train, train_members
from sags_brax.train import make_train

cfg = sags_brax.Config(skills=2, **json.loads(sys.argv[1]))
assert len(jax.devices()) == 2
one = train(cfg, progress=False, evaluate_at_end=False)
two = train(cfg, progress=False, evaluate_at_end=False, devices=2)
keys = json.loads(sys.argv[2])
curve = lambda a: [[r[k] for k in keys] for r in a.metrics]

# the buffer and the episodes really are split: one step of the sharded program
mesh = make_mesh(2)
init, step = make_train(cfg, mesh=mesh)
sh = state_shardings(jax.eval_shape(init, jax.random.PRNGKey(0)), mesh)
state, _ = jax.jit(step, out_shardings=(sh, None))(jax.jit(init, out_shardings=sh)(
    jax.random.PRNGKey(0)))
shards = [s.data.shape[0] for s in state.buffer.obs.addressable_shards]

names, members = sags_brax.sweep(cfg, None, seeds=2, progress=False, evaluate_at_end=False)
split = train_members([m.config for m in members], [None, None], names=names,
                      progress=False, evaluate_at_end=False, devices=2)
print(json.dumps({"one": curve(one), "two": curve(two), "shards": shards,
                  "members": [curve(m) for m in members], "split": [curve(m) for m in split]}))
"""


def _env(devices=None):
    env = dict(os.environ)
    flags = env.get("XLA_FLAGS", "")
    if devices:
        flags += f" --xla_force_host_platform_device_count={devices}"
    env["XLA_FLAGS"] = flags.strip()
    return env


@pytest.mark.slow  # 78 s; two processes on loopback stay fast
def test_two_host_devices_match_one():
    res = subprocess.run([sys.executable, "-c", TWO_DEVICES, json.dumps(TINY), json.dumps(KEYS)],
                         env=_env(2), capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    np.testing.assert_allclose(out["two"], out["one"], rtol=2e-3, atol=2e-3)
    assert out["shards"] == [8, 8]  # 16 buffer episodes, half on each device
    split, members = np.asarray(out["split"]), np.asarray(out["members"])
    # the members split over the devices: the first iteration is the same computation on
    # other batch shapes, equal to float rounding; later ones may differ by a sampled
    # action that the rounding flipped (on an AMD EPYC host, member 1 by up to 0.9% at
    # iterations 2 and 3), yet stay far closer than the other member's curve
    np.testing.assert_allclose(split[:, 0], members[:, 0], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(split, members, rtol=2e-2, atol=2e-2)
    assert np.max(np.abs(members[0] - members[1])) > 10 * np.max(np.abs(split - members))


def test_two_processes_on_loopback(tmp_path):
    """The launch example of the README: two processes, one device each, loopback."""
    out = tmp_path / "run"
    flags = [f"--set={k}={v}" for k, v in TINY.items() if k != "iterations"]
    env = _env()
    env["SAGS_BRAX"] = os.path.join(os.path.dirname(sys.executable), "sags-brax")
    res = subprocess.run(["bash", os.path.join(ROOT, "scripts", "two_processes.sh"), str(out),
                          "--skills", "2", "--iterations", "3", "--no-eval", *flags],
                         env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    agent = sags_brax.load(str(out))  # process 0 wrote a normal run directory
    multi = [[json.loads(line)[k] for k in KEYS] for line in open(out / "metrics.jsonl")]
    single = sags_brax.train(agent.config, progress=False, evaluate_at_end=False)
    np.testing.assert_allclose(multi, [[r[k] for k in KEYS] for r in single.metrics],
                               rtol=2e-3, atol=2e-3)


def test_more_devices_than_exist(tiny_config):
    with pytest.raises(ParallelError, match=r"--devices 2: only 1 cpu device\(s\) exist; "
                       r"allowed: 1 to 1 \(on CPU, start with XLA_FLAGS="):
        make_mesh(2)
    with pytest.raises(ParallelError, match="num_envs 8 does not split over 3 devices"):
        from sags_brax.parallel import check_split

        check_split(tiny_config(), 3)


def test_cli_device_and_coordinator_errors(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["train", "--devices", "4", "--out", str(out)]) == 2
    assert "--devices 4: only 1 cpu device(s) exist" in capsys.readouterr().err
    assert main(["train", "--devices", "0", "--out", str(out)]) == 2
    assert "--devices 0 is out of range" in capsys.readouterr().err
    assert main(["train", "--process-id", "1", "--out", str(out)]) == 2
    assert "need --coordinator" in capsys.readouterr().err
    assert main(["train", "--coordinator", "nohost", "--num-processes", "2", "--out",
                 str(out)]) == 2
    assert "expected host:port" in capsys.readouterr().err
    assert not out.exists()


def test_unreachable_coordinator(tmp_path):
    """Checked before JAX's runtime (which would abort the process)."""
    out = tmp_path / "r"
    exe = os.path.join(os.path.dirname(sys.executable), "sags-brax")
    res = subprocess.run([exe, "train", "--coordinator", "127.0.0.1:9", "--num-processes",
                          "2", "--process-id", "1", "--coordinator-timeout", "2", "--out",
                          str(out)], capture_output=True, text=True, timeout=120, env=_env())
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        "sags-brax: error: --coordinator 127.0.0.1:9 cannot be reached: nothing accepted a "
        "connection within 2 s (is process 0 started, at this address?)"]
    assert not out.exists()

"""A resumed run ends exactly where the uninterrupted run ends, whatever phase the kill
hit: here, after the stopping rule fired and before the final eval was written."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

# A tiny run whose stopping rule (Amoeba's, checked every 2 iterations from 4 on, passing
# once goal_hit >= 0: at the first check) fires at iteration 4 of a ceiling of 10. With
# ``hang``, the final eval writes a marker and waits to be killed.
SCRIPT = """
import dataclasses, os, sys, time
import sags_brax
from sags_brax import envs, runner
from sags_brax.config import Config
from sags_brax.programs import enable_cache

enable_cache()  # the test session's cache, $SAGS_BRAX_CACHE
info = envs.REGISTRY["amoeba"]
rule = dataclasses.replace(info.stopping, rule={"goal_hit": (">=", 0.0)}, first_check=4)
envs.REGISTRY["amoeba"] = dataclasses.replace(info, stopping=rule)
out, mode = sys.argv[1], sys.argv[2]
if mode == "hang":
    def hang(*args, **kwargs):
        open(out + ".evaluating", "w").close()
        time.sleep(600)
    runner._final_eval = hang
cfg = Config(skills=2, iterations=10, num_envs=8, episode_length=50, buffer_size=800,
             q_updates=10, batch_size=32, encoder_batch_size=50, checkpoint_every=100,
             stop_every=2)
if mode == "resume":
    sags_brax.train(None, out, resume=True, progress=False)
else:
    sags_brax.train(cfg, out, progress=False)
"""


def _run(out: str, mode: str) -> subprocess.Popen:
    """The script in a process of its own, its output in ``out.<mode>.log`` (a pipe
    nobody reads while the test polls would fill up and block it)."""
    with open(f"{out}.{mode}.log", "w") as log:
        return subprocess.Popen([sys.executable, "-c", SCRIPT, out, mode], stdout=log,
                                stderr=subprocess.STDOUT)


def _log(proc: subprocess.Popen) -> str:
    with open(f"{proc.args[-2]}.{proc.args[-1]}.log") as fh:
        return fh.read()[-3000:]


def _finish(proc: subprocess.Popen) -> None:
    proc.wait(timeout=600)
    assert proc.returncode == 0, _log(proc)


def _read(path: str) -> dict:
    with open(path) as fh:
        return json.load(fh)


@pytest.mark.slow  # 39 s; test_runs' time-budget stop and resume stays fast
def test_resume_after_the_stop_fired_ends_as_the_uninterrupted_run(tmp_path):
    straight, killed = str(tmp_path / "straight"), str(tmp_path / "killed")
    _finish(_run(straight, "run"))
    ev = _read(os.path.join(straight, "eval.json"))
    assert ev["stopped_early"] and ev["iterations"] == 4  # the rule fired at the 1st check

    proc = _run(killed, "hang")
    deadline = time.monotonic() + 600
    while not os.path.exists(killed + ".evaluating"):
        assert proc.poll() is None, _log(proc)
        assert time.monotonic() < deadline, "the run never reached its final eval"
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # the kill landed after the stop (its checkpoint is there) and before the eval
    assert not os.path.exists(os.path.join(killed, "eval.json"))
    assert sorted(os.listdir(os.path.join(killed, "checkpoints"))) == ["ckpt_00000004.msgpack"]

    _finish(_run(killed, "resume"))
    again = _read(os.path.join(killed, "eval.json"))
    assert again.keys() == ev.keys()
    for k in ev:  # the training time is each process's own clock
        if k != "train_wall_time":
            assert again[k] == ev[k], k
    with open(os.path.join(killed, "metrics.jsonl")) as fh:
        logged = [json.loads(line) for line in fh]
    assert [r["iteration"] for r in logged] == [1, 2, 3, 4]   # nothing trained again
    assert again["train_wall_time"] == logged[-1]["wall_time"]

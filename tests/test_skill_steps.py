"""``scripts/skill_steps.py``'s statistics against hand-computed values: only the steps
before the fall count, the reward is eq. 15's and splits into its gain and loss."""

import importlib.util
import math
import os

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
spec = importlib.util.spec_from_file_location(
    "skill_steps", os.path.join(ROOT, "scripts", "skill_steps.py"))
skill_steps = importlib.util.module_from_spec(spec)
spec.loader.exec_module(skill_steps)


def test_step_stats_count_the_steps_before_the_fall():
    w = np.array([[1.0, 0.0], [0.0, -1.0]])
    lat = np.zeros((2, 5, 2))
    lat[0, :, 0] = [0.0, 1.0, 4.0, 3.0, 3.0]   # steps +1, +3, -1, 0 along +e_0
    lat[1, :, 1] = [0.0, -0.5, -1.0, 5.0, 5.0]  # steps +0.5, +0.5 along -e_1, then -6
    lat[1, :, 0] = [0.0, 9.0, 9.0, 9.0, 9.0]    # the other dimension: not attended
    up = np.array([[True] * 5, [True, True, True, False, False]])  # falls at state 3
    s = skill_steps.step_stats(w, lat, up, floor=0.0)
    ls = lambda x: -math.log1p(math.exp(-x)) + math.log(2.0)
    r = [ls(1), ls(3), ls(-1), ls(0), ls(0.5), ls(0.5)]  # rollout 1: steps 0 and 1 only
    # the first never falls: its fall step is T + 1 = 5
    assert s["steps"] == 6 and s["fell"] == 0.5 and s["fall_step"] == (5 + 3) / 2
    assert math.isclose(s["reward"], sum(r) / 6, rel_tol=1e-6)
    assert math.isclose(s["gain"], sum(x for x in r if x > 0) / 6, rel_tol=1e-6)
    assert math.isclose(s["gain"] + s["loss"], s["reward"], rel_tol=1e-6)
    assert math.isclose(s["progress"], (1 + 3 - 1 + 0 + 0.5 + 0.5) / 6)
    assert math.isclose(s["saturated"], 1 / 6)  # the step of +3 only
    assert math.isclose(s["latent_step"], (1 + 3 + 1 + 0 + 9 + 0.5 + 0 + 0.5) / 12)
    # the step into the fall: rollout 1's third, from state 2 to 3, -6 along -e_1
    assert math.isclose(s["fall_progress"], -6.0)
    assert math.isclose(s["fall_reward"], ls(-6), rel_tol=1e-6)


def test_step_stats_floor_bounds_a_step_back():
    w = np.array([[1.0]])
    lat = np.array([[[0.0], [-50.0]]])
    s = skill_steps.step_stats(w, lat, np.ones((1, 2), bool), floor=1e-3)
    assert math.isclose(s["reward"], math.log(1e-3) + math.log(2.0), rel_tol=1e-5)
    assert s["fall_reward"] is None and s["fall_progress"] is None  # it never falls


@pytest.mark.slow  # a tiny SAC training and the script's own compile: about a minute
def test_ended_values_reads_a_runs_checkpoints(tmp_path, tiny_config):
    """``scripts/ended_values.py`` on a 2-iteration SAC run that cannot end: every sampled
    transition is live, and the table has one row per checkpoint."""
    import json
    import subprocess
    import sys

    import sags_brax

    out = str(tmp_path / "run")
    sags_brax.train(tiny_config(agent="sac", checkpoint_every=1), out=out, progress=False,
                    evaluate_at_end=False)
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "ended_values.py"),
                           "--run", out, "--batch", "64"], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = json.loads(proc.stdout)["rows"]
    assert [r["iteration"] for r in rows] == [1, 2]
    assert all(r["ended_share"] == 0.0 and r["ended"] is None and r["live"] for r in rows)

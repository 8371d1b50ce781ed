"""The CLI: bad input gets one clear line and a non-zero exit, never a traceback."""

import json
import math
import os

import numpy as np
import pytest

from sags_brax.cli import main


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("argv, message", [
    (["train", "--env", "pong", "--out", "{tmp}/x"], "env: unknown env 'pong'; allowed: amoeba"),
    (["train", "--skills", "0", "--out", "{tmp}/x"], "skills: 0 is out of range"),
    (["train", "--skills", "1000000", "--out", "{tmp}/x"], "skills: 1000000 is out of range"),
    (["train", "--set", "lr=-1", "--out", "{tmp}/x"], "lr: -1.0 is out of range"),
    (["train", "--set", "bogus=1", "--out", "{tmp}/x"], "unknown config key 'bogus'"),
    (["train", "--config", "{tmp}/missing.json"], "does not exist"),
    (["eval", "--run", "{tmp}/nowhere"], "run directory '{tmp}/nowhere' does not exist"),
    (["eval", "--run", "{tmp}"], "is not a sags_brax run: it has no config.json"),
    (["plan", "--run", "{run}", "--goal", "1.5,0"], "outside the arena"),
    (["plan", "--run", "{run}", "--goal", "0.5"],
     "malformed goal '0.5': expected x,y (2 numbers) for amoeba"),
    (["plan", "--run", "{run}", "--goal", "0.5,x"], "malformed goal '0.5,x'"),
    (["plan", "--run", "{run}", "--waypoints", "0.1,0.2 0.3"], "malformed waypoint '0.3'"),
    (["plan", "--run", "{run}", "--goal", "0.1,0.1", "--rule", "nope"],
     "unknown attention rule 'nope'"),
])
def test_bad_input_one_line(capsys, tmp_path, tiny_run, argv, message):
    argv = [a.format(tmp=tmp_path, run=tiny_run) for a in argv]
    code, out, err = run_cli(capsys, *argv)
    assert code != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sags-brax: error: "), err
    assert message.format(tmp=tmp_path) in lines[0]
    assert not os.path.exists(tmp_path / "x" / "checkpoints")


@pytest.mark.parametrize("flag, value, message", [
    ("--goal", "0.5", "malformed goal '0.5': expected x,y (2 numbers) for amoeba"),
    ("--goal", "0.5,x", "malformed goal '0.5,x': expected comma-separated numbers"),
    ("--waypoints", "0.1,0.2 0.3", "malformed waypoint '0.3': expected 2 numbers"),
])
def test_plan_and_render_word_a_bad_point_alike(capsys, tmp_path, tiny_run, flag, value,
                                                message):
    """One mistake, one message: plan and render parse points with one function."""
    errs = []
    for argv in (["plan", "--run", tiny_run], ["render", "--run", tiny_run, "--out",
                                              str(tmp_path / "v.mp4")]):
        code, _, err = run_cli(capsys, *argv, flag, value)
        assert code == 2, err
        errs.append(err.strip())
    assert errs[0] == errs[1] and errs[0].startswith(f"sags-brax: error: {message}"), errs
    assert not os.path.exists(tmp_path / "v.mp4")


def test_refuses_existing_out_unless_forced(capsys, tmp_path, tiny_run):
    code, _, err = run_cli(capsys, "train", "--out", tiny_run, "--iterations", "1")
    assert code == 2 and "already exists; use --resume" in err


def test_plan_and_eval_work(capsys, tiny_run, tmp_path):
    code, out, _ = run_cli(capsys, "plan", "--run", tiny_run, "--goal", "-0.5,0.3",
                           "--max-steps", "20", "--out", str(tmp_path / "p.json"))
    assert code == 0
    res = json.loads(out)
    assert res["steps"] == 20 and isinstance(res["arrived"], bool)
    assert len(json.load(open(tmp_path / "p.json"))["positions"]) == 21
    code, out, _ = run_cli(capsys, "plan", "--run", tiny_run, "--waypoints",
                           "0.1,0.1 -0.2,0.3", "--max-steps", "10")
    assert code == 0 and json.loads(out)["steps"] == 10
    # Algorithm 2's end: a goal within the radius of the start is reached at step 0, and
    # the body then gets the rest action for all 20 steps
    code, out, _ = run_cli(capsys, "plan", "--run", tiny_run, "--goal", "0.01,0",
                           "--max-steps", "20", "--on-arrival", "stop",
                           "--out", str(tmp_path / "s.json"))
    assert code == 0 and json.loads(out)["first_arrival_step"] == 0
    assert np.ptp(np.asarray(json.load(open(tmp_path / "s.json"))["positions"]), axis=0).max() == 0


def test_train_help_documents_every_field(capsys):
    from sags_brax.config import Config

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = capsys.readouterr().out
    import dataclasses

    for f in dataclasses.fields(Config):
        if f.name != "version":  # fields left unset resolve by env / method: said in help
            want = "unset" if f.default is None else repr(f.default)
            assert f"  {f.name:<20} default {want}" in out


def assert_one_line_error(code, err, *parts):
    """Exit code 2, one ``sags-brax: error:`` line holding every part, no traceback."""
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sags-brax: error: "), err
    for part in parts:
        assert part in lines[0], (part, lines[0])


# The run does not exist: a message about the flag shows it was checked before loading.
@pytest.mark.parametrize("argv, message", [
    (["plan", "--goal", "0.1,0.1", "--max-steps", "-1"],
     "--max-steps -1 is out of range; allowed: an integer >= 1"),
    (["plan", "--goal", "0.1,0.1", "--max-steps", "0"],
     "--max-steps 0 is out of range; allowed: an integer >= 1"),
    (["plan", "--goal", "0.1,0.1", "--alpha", "-1"],
     "--alpha -1.0 is out of range; allowed: a finite number >= 0"),
    (["plan", "--goal", "0.1,0.1", "--alpha", "inf"],
     "--alpha inf is out of range; allowed: a finite number >= 0"),
    (["plan", "--goal", "0.1,0.1", "--radius", "0"],
     "--radius 0.0 is out of range; allowed: a finite number > 0"),
    (["plan", "--goal", "0.1,0.1", "--radius", "nan"],
     "--radius nan is out of range; allowed: a finite number > 0"),
    (["plan", "--goal", "0.1,0.1", "--radius", "-0.5"],
     "--radius -0.5 is out of range; allowed: a finite number > 0"),
    (["plan", "--goal", "0.1,0.1", "--approach", "-0.1"],
     "--approach -0.1 is out of range; allowed: a finite number >= 0"),
    (["eval", "--approach", "nan"],
     "--approach nan is out of range; allowed: a finite number >= 0"),
    (["render", "--steps", "0"], "--steps 0 is out of range; allowed: an integer >= 1"),
    (["render", "--alpha", "-1"], "--alpha -1.0 is out of range; allowed: a finite number >= 0"),
    (["render", "--radius", "nan"], "--radius nan is out of range; allowed: a finite number > 0"),
])
def test_bad_plan_and_render_flags_before_loading(capsys, tmp_path, argv, message):
    code, out, err = run_cli(capsys, argv[0], "--run", str(tmp_path / "nowhere"), *argv[1:])
    assert_one_line_error(code, err, message)
    assert out == ""


@pytest.mark.parametrize("flags", [["--set", "lr=0.01"], ["--config", "c.json"],
                                   ["--env", "amoeba"], ["--skills", "2"], ["--seed", "0"]])
def test_resume_refuses_config_flags(capsys, tmp_path, tiny_run, flags):
    before = open(os.path.join(tiny_run, "config.json")).read()
    code, _, err = run_cli(capsys, "train", "--resume", tiny_run, "--quiet", *flags)
    assert_one_line_error(code, err, f"{flags[0]} cannot be used with --resume",
                          f"keeps the config saved in {tiny_run}")
    assert open(os.path.join(tiny_run, "config.json")).read() == before


def copy_run(src, dst):
    import shutil

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("tb"))
    return str(dst)


def test_resume_refuses_fewer_iterations_than_done(capsys, tmp_path, tiny_run):
    run = copy_run(tiny_run, tmp_path / "r")    # 2 iterations done
    before = open(os.path.join(run, "config.json")).read()
    ckpts = sorted(os.listdir(os.path.join(run, "checkpoints")))
    code, _, err = run_cli(capsys, "train", "--resume", run, "--iterations", "1", "--quiet")
    assert_one_line_error(code, err, "iterations 1", "already done 2 iterations")
    assert open(os.path.join(run, "config.json")).read() == before
    assert sorted(os.listdir(os.path.join(run, "checkpoints"))) == ckpts


def test_resume_with_more_iterations_extends_the_run(capsys, tmp_path, tiny_run):
    run = copy_run(tiny_run, tmp_path / "r")    # 2 iterations done of 2
    code, _, err = run_cli(capsys, "train", "--resume", run, "--iterations", "3", "--quiet",
                           "--no-eval")
    assert code == 0, err
    assert f"resuming {run}: iterations 2 -> 3" in err
    assert json.load(open(os.path.join(run, "config.json")))["iterations"] == 3
    its = [json.loads(line)["iteration"] for line in open(os.path.join(run, "metrics.jsonl"))]
    assert its == [1, 2, 3]
    assert sorted(os.listdir(os.path.join(run, "checkpoints")))[-1] == "ckpt_00000003.msgpack"
    # the same count again: nothing left to do, nothing changed
    code, _, err = run_cli(capsys, "train", "--resume", run, "--iterations", "3", "--quiet",
                           "--no-eval")
    assert code == 0, err
    assert "->" not in err
    its = [json.loads(line)["iteration"] for line in open(os.path.join(run, "metrics.jsonl"))]
    assert its == [1, 2, 3]


def test_internal_value_error_is_not_called_a_user_error(capsys, monkeypatch):
    from sags_brax.commands import evaluate as eval_command
    from sags_brax.errors import InputError

    def bug(args):
        raise ValueError("an internal bug")

    monkeypatch.setattr(eval_command, "run", bug)
    with pytest.raises(ValueError, match="an internal bug"):
        main(["eval", "--run", "anywhere"])
    assert "sags-brax: error" not in capsys.readouterr().err

    def bad_input(args):
        raise InputError("a bad value")

    monkeypatch.setattr(eval_command, "run", bad_input)
    code, _, err = run_cli(capsys, "eval", "--run", "anywhere")
    assert_one_line_error(code, err, "a bad value")


def test_every_input_error_class_is_an_input_error():
    from sags_brax.checkpoint import CheckpointError
    from sags_brax.commands.args import UsageError
    from sags_brax.config import ConfigError
    from sags_brax.errors import InputError
    from sags_brax.runner import DivergenceError, RunDirError

    for cls in (UsageError, ConfigError, CheckpointError, RunDirError):
        assert issubclass(cls, InputError), cls
    assert not issubclass(DivergenceError, InputError)


EVAL_KEYS = ("log_q", "coverage", "goal_hit", "goal_end", "goal_dist", "goal_steps",
             "waypoint_done")


def amoeba_coverage(pos):
    """By hand: the fraction of Amoeba's 20 x 20 cells of [-1, 1]^2 (side 0.1) that the
    positions ``[..., 2]`` visit (float32, as the positions; the walls clip into the edge
    cells)."""
    xy = np.asarray(pos, np.float32).reshape(-1, 2)
    ij = np.clip(np.floor((xy + np.float32(1)) / np.float32(2) * np.float32(20)), 0, 19)
    return len({(int(i), int(j)) for i, j in ij}) / 400


def test_eval_writes_its_metrics(capsys, tmp_path, eval_records):
    run = str(tmp_path / "r")
    code, _, err = run_cli(capsys, "train", "--out", run, "--skills", "2", "--iterations", "1",
                           "--no-eval", "--quiet", "--set", "num_envs=8",
                           "--set", "episode_length=50", "--set", "buffer_size=800",
                           "--set", "q_updates=10", "--set", "batch_size=32",
                           "--set", "encoder_batch_size=50")
    assert code == 0, err
    code, out, err = run_cli(capsys, "eval", "--run", run, "--seed", "3")
    assert code == 0, err
    ev = json.load(open(os.path.join(run, "eval_seed3.json")))
    for k in EVAL_KEYS:
        assert isinstance(ev[k], float) and math.isfinite(ev[k]), (k, ev[k])
    assert ev["seed"] == 3
    # how each row chose its skills: the planner; random actions choose none
    assert (ev["goal_rule"], ev["untrained"]["goal_rule"]) == ("planner", "planner")
    assert ev["random_policy"]["goal_rule"] == "random"
    # coverage and the goal metrics recomputed from the eval's own rollouts and plans: the
    # agent's (the first), the random actions' and the untrained agent's
    p, records = ev["protocol"], list(eval_records)
    cov = [r for r in records if r["kind"] == "rollouts" and r["steps"] == p["coverage_steps"]
           and len(r["w"]) == p["coverage_skills"] and r["alpha"] == p["coverage_alpha"]]
    agent = cov[0]["agent"]
    rows = {"agent": [r for r in cov if r["agent"] is agent and not r["random"]],
            "random_policy": [r for r in cov if r["agent"] is agent and r["random"]],
            "untrained": [r for r in cov if r["agent"] is not agent]}
    assert [len(v) for v in rows.values()] == [1, 1, 1], [len(v) for v in rows.values()]
    for name, (r,) in rows.items():
        row = ev if name == "agent" else ev[name]
        assert row["coverage"] == pytest.approx(amoeba_coverage(r["pos"]), abs=1e-12), name
        assert row["coverage_cells"] == round(400 * amoeba_coverage(r["pos"])), name
    (plan,) = [r for r in records if r["kind"] == "plans" and r["agent"] is agent
               and not r["random"] and r["steps"] == p["goal_steps"]]
    goals = plan["goals"][:, 0]
    assert goals.shape == (p["goals"], 2)
    final = np.sqrt(((plan["pos"][:, -1].astype(np.float64) - goals) ** 2).sum(-1))
    assert ev["goal_dist"] == pytest.approx(final.mean(), rel=1e-6)
    assert ev["goal_end"] == pytest.approx(np.mean(final < p["radius"]))
    assert ev["goal_hit"] == pytest.approx(np.mean(plan["reached"][:, 0] >= 0))
    for k in ("goal_hit", "goal_end", "waypoint_done"):
        assert 0 <= ev[k] <= 1, (k, ev[k])
    assert ev["goal_end"] <= ev["goal_hit"]   # ending on a goal is hitting it
    steps = ev["protocol"]["goal_steps"]
    assert 0 <= ev["goal_steps"] <= steps
    if ev["goal_hit"] == 0:            # every miss counts the whole budget
        assert ev["goal_steps"] == steps
    # stdout: the same metrics, without the protocol
    printed = json.loads(out)
    assert "protocol" not in printed
    assert printed == {k: v for k, v in ev.items() if k != "protocol"}
    assert ev["protocol"]["on_arrival"] == "plan"
    # --on-arrival stop: Amoeba at rest holds its pose, so every goal hit is a goal ended
    code, _, err = run_cli(capsys, "eval", "--run", run, "--seed", "3", "--on-arrival", "stop",
                           "--out", str(tmp_path / "stop.json"))
    assert code == 0, err
    ev_stop = json.load(open(tmp_path / "stop.json"))
    assert ev_stop["protocol"]["on_arrival"] == "stop"
    assert ev_stop["goal_hit"] == ev["goal_hit"] and ev_stop["goal_end"] == ev_stop["goal_hit"]


def test_compile_cache_switch(monkeypatch, tmp_path):
    import jax

    from sags_brax import programs

    monkeypatch.setenv("SAGS_BRAX_CACHE", str(tmp_path / "c"))
    assert programs.cache_dir() == str(tmp_path / "c")
    monkeypatch.setenv("SAGS_BRAX_COMPILE_CACHE", "0")
    assert programs.enable_cache() is None  # off: JAX's setting untouched
    monkeypatch.setenv("SAGS_BRAX_COMPILE_CACHE", "1")
    before = jax.config.jax_compilation_cache_dir
    try:
        assert programs.enable_cache() == str(tmp_path / "c")
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "c")
        assert (tmp_path / "c").is_dir()
    finally:
        jax.config.update("jax_compilation_cache_dir", before)


def test_building_the_parser_does_not_import_matplotlib():
    """Every command builds the whole parser; matplotlib (0.3 to 0.45 s) is imported only
    where something is drawn."""
    import subprocess
    import sys

    code = ("import sys; from sags_brax.cli import build_parser; build_parser(); "
            "assert 'matplotlib' not in sys.modules, sorted(m for m in sys.modules "
            "if m.startswith('matplotlib'))[:3]")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-500:]

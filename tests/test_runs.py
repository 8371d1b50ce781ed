"""Runs that survive: atomic checkpoints, resume after SIGKILL, divergence guard, logs."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

import sags_brax
from sags_brax.cli import main
from sags_brax.hooks import DivergenceError
from sags_brax.rundir import RunDir
from sags_brax.train import make_train

PY = sys.executable


def final_state(run_dir):
    run = RunDir(run_dir)
    init, _ = make_train(run.config())
    template = jax.jit(init)(jax.random.PRNGKey(0))
    return run.restore(template, run.latest()[1])


def write_cfg(path, cfg):
    path.write_text(json.dumps(cfg.to_dict()))
    return str(path)


def cli(*args, timeout=300):
    return subprocess.run([PY, "-m", "sags_brax.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def logged_iterations(run_dir):
    """The iterations in ``metrics.jsonl``'s complete lines (one being written is left out)."""
    path = os.path.join(run_dir, "metrics.jsonl")
    if not os.path.exists(path):
        return []
    with open(path) as fh:
        return [json.loads(line)["iteration"] for line in fh if line.endswith("\n")]


def checkpointed(run_dir):
    """The iterations of the run's checkpoints (``checkpoints/ckpt_<iteration>.msgpack``;
    one being written has another name until it is complete)."""
    names = os.listdir(os.path.join(run_dir, "checkpoints")) \
        if os.path.isdir(os.path.join(run_dir, "checkpoints")) else []
    return sorted(int(m.group(1)) for m in map(re.compile(r"ckpt_(\d{8})\.msgpack$").match,
                                                names) if m)


@pytest.mark.slow  # 41 s; the time budget's stop and resume stays fast
def test_resume_after_sigkill_matches_uninterrupted(tmp_path, tiny_config):
    # an iteration here takes some 25 ms (2 cores): the kill, sent within some 10 ms of the
    # first checkpoint (iteration 4), lands with some 95 iterations (2 s) still to go
    n = 100
    cfg_file = write_cfg(tmp_path / "c.json", tiny_config(iterations=n, checkpoint_every=4,
                                                          keep_checkpoints=2))
    ref, cut = str(tmp_path / "ref"), str(tmp_path / "cut")
    r = cli("train", "--config", cfg_file, "--out", ref, "--no-eval", "--quiet")
    assert r.returncode == 0, r.stderr
    # with the final eval: a run that got to its end would write eval.json
    with open(tmp_path / "cut.err", "w") as err:
        proc = subprocess.Popen([PY, "-m", "sags_brax.cli", "train", "--config", cfg_file,
                                 "--out", cut, "--quiet"], stdout=subprocess.DEVNULL,
                                stderr=err)
    try:
        # kill once an iteration past a checkpoint is logged: the resume then drops it
        deadline = time.time() + 240
        while True:
            ck = checkpointed(cut)
            if ck and any(i > ck[-1] for i in logged_iterations(cut)):
                break
            assert proc.poll() is None, \
                f"the run ended before a kill: {(tmp_path / 'cut.err').read_text()[-2000:]}"
            assert time.time() < deadline, "no checkpoint within 240 s"
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    # the kill landed mid-run: fewer iterations logged and checkpointed than configured,
    # and no final eval (the log most likely runs past the last checkpoint: that the
    # resume drops)
    logged, ck = logged_iterations(cut), checkpointed(cut)
    assert logged == list(range(1, len(logged) + 1)) and len(logged) < n, logged
    assert 4 <= ck[-1] <= len(logged), (ck, len(logged))
    assert not os.path.exists(os.path.join(cut, "eval.json"))
    r = cli("train", "--resume", cut, "--no-eval", "--quiet")
    assert r.returncode == 0, r.stderr
    a, b = final_state(ref), final_state(cut)
    assert int(a.iteration) == int(b.iteration) == n
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))  # bitwise on CPU
    la = [json.loads(line) for line in open(os.path.join(ref, "metrics.jsonl"))]
    lb = [json.loads(line) for line in open(os.path.join(cut, "metrics.jsonl"))]
    assert [r["iteration"] for r in lb] == list(range(1, n + 1))
    for ra, rb in zip(la, lb, strict=True):
        assert {k: v for k, v in ra.items() if k != "wall_time"} == \
            {k: v for k, v in rb.items() if k != "wall_time"}
    assert checkpointed(cut) == [n - 4, n]  # keeps the last K


def test_corrupt_and_truncated_checkpoints_are_refused(tmp_path, tiny_run, capsys):
    import shutil

    run = str(tmp_path / "run")
    shutil.copytree(tiny_run, run)
    ck = RunDir(run).latest()[1]
    data = open(ck, "rb").read()
    open(ck, "wb").write(data[: len(data) // 2])
    assert main(["eval", "--run", run]) == 2
    assert "corrupt or truncated" in capsys.readouterr().err
    open(ck, "wb").write(data[:-10] + b"0123456789")
    assert main(["plan", "--run", run, "--goal", "0,0"]) == 2
    assert "checksum mismatch" in capsys.readouterr().err
    open(ck, "wb").write(b"hello")
    assert main(["train", "--resume", run, "--quiet"]) == 2
    assert "not a sags_brax checkpoint" in capsys.readouterr().err


def test_loading_a_run_reads_its_checkpoints_networks(tiny_run):
    """``load`` reads only the networks out of the last checkpoint (no template of the
    whole training state): bitwise the arrays of the whole state restored."""
    from sags_brax.agents import make_learner

    agent = sags_brax.load(tiny_run)
    state = final_state(tiny_run)
    want = (make_learner(agent.config, agent.env).policy_params(state.agent), state.enc_params)
    got = (agent.policy_params, agent.enc_params)
    assert jax.tree.structure(got) == jax.tree.structure(want)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_run_of_another_version_or_bad_config(tmp_path, tiny_run, capsys):
    import shutil

    run = str(tmp_path / "run")
    shutil.copytree(tiny_run, run)
    cfg = json.load(open(os.path.join(run, "config.json")))
    json.dump({**cfg, "version": 99}, open(os.path.join(run, "config.json"), "w"))
    assert main(["eval", "--run", run]) == 2
    assert "config version 99 is not supported" in capsys.readouterr().err
    json.dump({**cfg, "skills": 3}, open(os.path.join(run, "config.json"), "w"))
    assert main(["eval", "--run", run]) == 2   # checkpoint of a 2-skill net
    assert "does not fit this config" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"skills": "two"}))
    assert main(["train", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "skills: expected an integer, got 'two'" in capsys.readouterr().err
    bad.write_text("{not json")
    assert main(["train", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "is not valid JSON" in capsys.readouterr().err


def test_divergence_guard_stops_and_keeps_last_good(tmp_path, tiny_config):
    out = str(tmp_path / "div")
    cfg = tiny_config(iterations=30, lr=1.0, encoder_lr=1.0, checkpoint_every=1)
    with pytest.raises(DivergenceError, match=r"diverged at iteration (\d+): (\w+)") as e:
        sags_brax.train(cfg, out, progress=False, evaluate_at_end=False)
    bad_iter = int(str(e.value).split("iteration ")[1].split(":")[0])
    ckpts = RunDir(out).checkpoints()
    assert ckpts and ckpts[-1][0] == bad_iter - 1
    state = final_state(out)
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(state.agent.q))
    log = [json.loads(line) for line in open(os.path.join(out, "metrics.jsonl"))]
    assert len(log) == bad_iter - 1


def test_force_refuses_to_clear_a_non_run(tmp_path, capsys):
    other = tmp_path / "notarun"
    other.mkdir()
    (other / "precious.txt").write_text("keep me")
    assert main(["train", "--out", str(other), "--force", "--quiet"]) == 2
    assert "refuses to clear" in capsys.readouterr().err
    assert (other / "precious.txt").exists()


@pytest.fixture
def tmpfs(tmp_path):
    """Mount a tiny tmpfs (as root); yields a function mount(size, readonly) -> path."""
    mounted = []

    def mount(size="64k", readonly=False):
        d = tmp_path / f"mnt{len(mounted)}"
        d.mkdir()
        opts = f"size={size}" + (",ro" if readonly else "")
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(d)],
                           capture_output=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
        mounted.append(d)
        return d

    yield mount
    for d in mounted:
        subprocess.run(["umount", str(d)], capture_output=True)


def test_read_only_output_directory(tmpfs, capsys):
    ro = tmpfs(readonly=True)
    assert main(["train", "--out", str(ro / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "cannot write to output directory" in err
    assert "Read-only file system" in err


def test_full_disk_is_one_line_and_leaves_no_partial_checkpoint(tmpfs, tmp_path, capsys,
                                                                  tiny_config):
    full = tmpfs(size="96k")
    cfg_file = write_cfg(tmp_path / "c.json", tiny_config(iterations=3))
    code = main(["train", "--config", cfg_file, "--out", str(full / "run"), "--quiet",
                 "--no-eval"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "No space left on device" in err[0]
    leftovers = [f for f in os.listdir(full / "run" / "checkpoints") if ".tmp" in f] \
        if os.path.isdir(full / "run" / "checkpoints") else []
    assert leftovers == []


def test_time_budget_stops_with_a_checkpoint_and_resumes_on(tmp_path, tiny_config, capsys):
    """``max_seconds``: the run ends after the iteration that spends the budget (here the
    first), checkpointed there, its eval saying so; a resume trains on to the ceiling."""
    out = str(tmp_path / "budget")
    cfg = tiny_config(iterations=4, checkpoint_every=10)
    agent = sags_brax.train(cfg, out, progress=True, max_seconds=1e-9)
    assert agent.eval["iterations"] == 1 and agent.eval["stopped_by"] == "deadline"
    assert [it for it, _ in RunDir(out).checkpoints()] == [1]
    assert "the time budget (max_minutes, or max_seconds / --max-minutes) is spent" in \
        capsys.readouterr().err
    resumed = sags_brax.train(None, out, resume=True, progress=False)
    assert resumed.eval["iterations"] == 4 and resumed.eval["stopped_by"] is None
    for bad in (0, -1.0, float("inf"), "5"):
        with pytest.raises(sags_brax.errors.InputError, match="max_seconds must be a "
                                                               "positive number"):
            sags_brax.train(cfg, None, max_seconds=bad)
    assert main(["train", "--out", str(tmp_path / "m"), "--max-minutes", "0"]) == 2
    assert "--max-minutes must be a positive number, got 0" in capsys.readouterr().err


def test_the_deadline_stops_before_an_iteration_that_would_overrun():
    """At 10 s an iteration after the first (12 s), a 35 s budget ends at the third
    iteration (32 s: a fourth would end at 42), and a 43 s one at the fourth."""
    from types import SimpleNamespace

    from sags_brax.hooks import Deadline

    for seconds, last in ((35.0, 3), (43.0, 4)):
        deadline, stops = Deadline(seconds), []
        for it, wall in enumerate((12.0, 22.0, 32.0, 42.0, 52.0), start=1):
            if deadline(SimpleNamespace(wall=wall, metrics={0: {}})):
                stops.append(it)
        assert stops[0] == last, (seconds, stops)


def test_the_configs_time_budget_counts_the_whole_run(tmp_path, tiny_config, monkeypatch):
    """``max_minutes`` budgets the run, not the process: a resume trains what is left of
    it (a run its budget stopped stays stopped), and ``max_seconds`` replaces it. A
    multi-process run has none (its processes' clocks differ)."""
    import jax

    from sags_brax.hooks import Member
    from sags_brax.runner import _budget

    cfg = tiny_config(iterations=4, checkpoint_every=10, max_minutes=1.0)
    assert _budget(Member(cfg, wall_before=20.0), 3, None) == 40.0
    assert _budget(Member(cfg, wall_before=20.0), 3, 5.0) == 5.0
    assert _budget(Member(cfg.replace(max_minutes=None)), 0, None) is None
    spent = Member(cfg, wall_before=61.0)
    _budget(spent, 3, None)
    assert (spent.stopped_at, spent.stopped_by) == (3, "deadline")
    out = str(tmp_path / "budget")
    agent = sags_brax.train(cfg.replace(max_minutes=1e-9), out, progress=False)
    assert agent.eval["iterations"] == 1 and agent.eval["stopped_by"] == "deadline"
    again = sags_brax.train(None, out, resume=True, progress=False)
    assert again.eval["iterations"] == 1 and again.eval["stopped_by"] == "deadline"
    assert len(RunDir(out).metrics()) == 1
    on = sags_brax.train(None, out, resume=True, progress=False, max_seconds=1e6)
    assert on.eval["iterations"] == 4 and on.eval["stopped_by"] is None
    monkeypatch.setattr(jax, "process_count", lambda: 2)
    assert _budget(Member(cfg, wall_before=61.0), 3, None) is None
    with pytest.raises(sags_brax.errors.InputError, match="multi-process run goes to its"):
        sags_brax.train(cfg, str(tmp_path / "mp"), max_seconds=5.0)
    assert not os.path.exists(tmp_path / "mp")


@pytest.mark.parametrize("order", ["as_built", "reversed"])
def test_hooks_in_any_order_make_the_same_run(tmp_path, tiny_config, monkeypatch, order):
    """The deciders only decide and the loop applies their merged decisions, so the hooks'
    order cannot change a run: here the stopping rule (made to pass at iteration 1) and
    the deadline (spent at iteration 1) both stop the run there, and in either order the
    log, the checkpoints and the stop are the same: a rule met wins over the budget."""
    from sags_brax import hooks, runner, stopping

    monkeypatch.setattr(stopping, "checks_at", lambda cfg, it: it == 1)
    monkeypatch.setattr(stopping, "validate", lambda agent: {"passed": True, "goal_hit": 0.5})
    built = runner.default_hooks

    def shuffled(*args, **kwargs):
        h = built(*args, **kwargs)
        if order == "reversed":
            h = hooks.Hooks(h.deciders[::-1], h.recorders[::-1])
        return h

    monkeypatch.setattr(runner, "default_hooks", shuffled)
    monkeypatch.setattr(runner, "evaluate", lambda *args, **kwargs: {})  # the final eval's
    monkeypatch.setenv("SAGS_BRAX_WARM_EVAL", "0")
    out = str(tmp_path / order)
    cfg = tiny_config(iterations=3, checkpoint_every=10, stop_every=1)
    agent = sags_brax.train(cfg, out, progress=False, max_seconds=1e-9)
    assert agent.eval["stopped_by"] == "rule" and agent.eval["iterations"] == 1
    run = RunDir(out)
    assert [it for it, _ in run.checkpoints()] == [1]
    assert [r["iteration"] for r in run.metrics()] == [1]
    assert run.metrics()[0]["val_goal_hit"] == 0.5 and "val_passed" not in run.metrics()[0]
    assert agent.metrics[0]["val_goal_hit"] == 0.5


def test_merged_decisions_do_not_depend_on_their_order():
    from sags_brax.hooks import Decision, merge

    a = {0: Decision(stop="deadline"), 1: Decision(stop="deadline")}
    b = {0: Decision(stop="rule", metrics={"val_x": 1.0}), 1: Decision(error="NaN")}
    for ds in ([a, b], [b, a]):
        m = merge(ds)
        assert m[0] == Decision(stop="rule", metrics={"val_x": 1.0})
        assert m[1].error == "NaN"

"""Seeds and sweeps in one program (sags_brax.sweep): member k is the single run with its
seed and values; every member directory is a normal run; bad sweeps fail before writing."""

import json
import math
import os

import numpy as np
import pytest

import sags_brax
from sags_brax.cli import main
from sags_brax.sweep import SweepError, members, parse_grid

KEYS = ("log_q", "reward", "q_loss", "encoder_loss", "latent_step")
RTOL = ATOL = 2e-3  # a member against its single run: one program against another


def _excess(a, b):
    """How far ``a`` is from ``b`` in units of the tolerance (<= 1: equal to it)."""
    return float((np.abs(a - b) / (ATOL + RTOL * np.abs(b))).max())


def _curves(agent):
    return np.array([[r[k] for k in KEYS] for r in agent.metrics])


def test_member_equals_single_run(tmp_path, tiny_config):
    cfg = tiny_config(iterations=3, seed=5)
    out = str(tmp_path / "sweep")
    names, agents = sags_brax.sweep(cfg, out, seeds=2, grid={"lr": [1e-3, 3e-4]},
                                    progress=False, evaluate_at_end=False)
    assert names == ["lr0.001_seed5", "lr0.001_seed6", "lr0.0003_seed5", "lr0.0003_seed6"]
    for k in (1, 2):  # another seed; another learning rate
        member = agents[k]
        assert member.config == cfg.replace(seed=5 + k % 2, lr=[1e-3, 3e-4][k // 2])
        single = sags_brax.train(member.config, progress=False, evaluate_at_end=False)
        np.testing.assert_allclose(_curves(member), _curves(single), rtol=RTOL, atol=ATOL)
    # members really differ (the seed and the rate reach the program), by far more than
    # the tolerance above accepts (some 100 times here): a rate without effect fails
    assert _excess(_curves(agents[0]), _curves(agents[1])) > 10  # another seed
    assert _excess(_curves(agents[0]), _curves(agents[2])) > 10  # another rate

    # each member is a normal run directory: loadable, resumable
    d = os.path.join(out, names[3])
    assert sags_brax.load(d).config.lr == 3e-4
    resumed = sags_brax.train(None, d, resume=True, iterations=4, progress=False,
                              evaluate_at_end=False)
    assert [r["iteration"] for r in resumed.metrics] == [1, 2, 3, 4]
    meta = json.loads(open(os.path.join(out, "sweep.json")).read())
    assert meta["members"] == names
    summary = json.loads(open(os.path.join(out, "summary.json")).read())
    assert [g["members"] for g in summary["groups"]] == [2, 2]
    assert "| lr | members |" in open(os.path.join(out, "summary.md")).read()


def test_summary_means_over_seeds(tiny_config):
    from sags_brax.sweep import summarise

    class A:
        def __init__(self, hit):
            self.eval, self.error = {"goal_hit": hit}, None

    cfgs = [tiny_config(seed=s, alpha=a) for a in (0.1, 0.2) for s in (0, 1)]
    rows, groups = summarise(["a", "b", "c", "d"], cfgs, [A(0.2), A(0.6), A(1.0), A(1.0)],
                             {"alpha": [0.1, 0.2]})
    assert groups[0]["goal_hit"] == pytest.approx(0.4)
    # the sample std (n - 1, sags_brax.stats): (0.2^2 + 0.2^2) / 1 = 0.08
    assert groups[0]["goal_hit_std"] == pytest.approx(math.sqrt(0.08))
    assert groups[1]["goal_hit_std"] == 0.0 and rows[1]["seed"] == 1


@pytest.mark.parametrize("seeds, grid, match", [
    (0, None, "--seeds 0 is out of range; allowed: an integer >= 1"),
    (2, {"skills": [2, 4]}, "--grid skills: it changes the program's shapes"),
    (2, {"bogus": [1.0]}, "--grid bogus: no such config field"),
    (1, {"alpha": [0.1, -1.0]}, "--grid: alpha: -1.0 is out of range"),
])
def test_bad_sweeps_fail_before_writing(tmp_path, seeds, grid, match, tiny_config):
    out = tmp_path / "never"
    with pytest.raises(SweepError, match=match):
        sags_brax.sweep(tiny_config(), str(out), seeds=seeds, grid=grid, progress=False)
    assert not out.exists()


def test_parse_grid(tiny_config):
    assert parse_grid(["lr=1e-3,3e-4", "alpha=0.1"]) == {"lr": [1e-3, 3e-4], "alpha": [0.1]}
    with pytest.raises(SweepError, match="expected comma-separated numbers"):
        parse_grid(["lr=fast"])
    with pytest.raises(SweepError, match="given twice"):
        parse_grid(["lr=1", "lr=2"])
    assert len(members(tiny_config(), 3, {"lr": [1e-3, 2e-3]})) == 6
    with pytest.raises(SweepError, match="both be named 'lr0.001_seed0'"):
        members(tiny_config(), 1, {"lr": [1e-3, 1e-3]})


def test_cli_sweep_errors(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["train", "--seeds", "0", "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == \
        "sags-brax: error: --seeds 0 is out of range; allowed: an integer >= 1"
    assert main(["train", "--grid", "episode_length=10,20", "--out", str(out)]) == 2
    assert "sweepable: lr, encoder_lr, alpha, lambda_l, reward_scale" in capsys.readouterr().err
    assert main(["train", "--resume", str(out), "--seeds", "2"]) == 2
    assert "--seeds cannot be used with --resume" in capsys.readouterr().err
    assert not out.exists()


def test_sweep_dir_is_refused_unless_forced_and_ours(tmp_path, tiny_config):
    from sags_brax.runner import RunDirError

    out = tmp_path / "taken"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(RunDirError, match="already exists; use --force to start over"):
        sags_brax.sweep(tiny_config(), str(out), seeds=2, progress=False)
    with pytest.raises(RunDirError, match="not a sags_brax sweep directory "
                       r"\(no sweep.json\)"):
        sags_brax.sweep(tiny_config(), str(out), seeds=2, force=True, progress=False)
    assert sorted(os.listdir(out)) == ["notes.txt"]

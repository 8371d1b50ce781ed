"""``sags-brax compare``: three methods trained and evaluated alike, end to end on a tiny
budget, each env's rows with how they were made; bad input writes nothing; a short run of
each method beats its untrained agent."""

import importlib
import json
import os
import re

import numpy as np
import pytest

import sags_brax
import sags_brax.errors
from sags_brax.agent import untrained
from sags_brax.cli import main

TINY = ["--iterations", "2", "--skills", "2", "--set", "num_envs=8", "--set",
        "episode_length=50", "--set", "buffer_size=800", "--set", "q_updates=10", "--set",
        "batch_size=32", "--set", "encoder_batch_size=50"]


@pytest.mark.slow  # 79 s
def test_compare_end_to_end(tmp_path, capsys):
    out, report = str(tmp_path / "runs"), str(tmp_path / "res" / "COMPARE.md")
    code = main(["compare", "--env", "amoeba", "--seeds", "1", "--out", out, "--report",
                 report, "--quiet", "--note", "a tiny budget", *TINY])
    assert code == 0, capsys.readouterr().err
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"sags", "diayn", "metra"}
    assert all(s["runs"] == 1 for s in summary.values())
    store = json.load(open(tmp_path / "res" / "compare.json"))
    r = store["amoeba"]
    assert r["env_steps"] == 2 * 8 * 50 and r["seeds"] == 1
    for m in ("sags", "diayn", "metra"):
        res = r["methods"][m]
        assert res["config"]["method"] == m and res["config"]["iterations"] == 2
        run = res["runs"][0]
        agent = sags_brax.load(os.path.join(out, "amoeba", m, run["member"]))
        assert agent.method.name == m
        # the chance row is the eval of this method's agent as initialised (the first
        # seed's), at the eval seed: measured again here, from a fresh untrained agent
        chance = res["chance"]["untrained"]
        again = sags_brax.evaluate(untrained(agent.config, agent.env), seed=r["eval_seed"],
                                   chance=False, tours=False)
        for k in ("coverage", "coverage_cells", "goal_hit", "goal_dist", "log_q"):
            assert chance[k] == again[k], (m, k, chance[k], again[k])
        # Amoeba's 20 x 20 cells, by hand
        assert chance["coverage"] == chance["coverage_cells"] / 400
        assert run["goal_rule"] == ("best_of_k" if m == "diayn" else "planner")
        # how the rows were made: this command (rebuilt from its arguments, as main was
        # called with a list), the commit, cores and each run's eval seed
        prov = res["provenance"]
        assert prov["command"].startswith("sags-brax compare --env amoeba --methods "
                                          "sags,diayn,metra --seeds 1 ")
        assert re.fullmatch(r"[0-9a-f]{40}(-dirty)?|unknown", prov["commit"])
        assert prov["cores"] == os.cpu_count() and prov["eval_seeds"][m] == [r["eval_seed"]]
        assert run["eval_seed"] == 0
    # per env: one command made all three methods
    (env_prov,) = r["provenance"]
    assert env_prov["methods"] == ["sags", "diayn", "metra"]
    assert env_prov["command"] == prov["command"] and env_prov["date"] == prov["date"]
    # DIAYN has no planner: reach refuses, best_skill keeps the skill ending nearest
    diayn = sags_brax.load(r["methods"]["diayn"]["runs"][0]["run_dir"])
    with pytest.raises(sags_brax.errors.InputError, match="method diayn has no zero-shot"):
        diayn.reach([0.5, 0.5])
    w, rec = diayn.best_skill([0.5, 0.5], steps=20)
    ends = [diayn.rollout(e, steps=20, alpha=0.0)["pos"][-1] for e in np.eye(2)]
    dist = [np.linalg.norm(e - [0.5, 0.5]) for e in ends]
    assert rec["pos"].shape == (21, 2) and w.tolist() == np.eye(2)[np.argmin(dist)].tolist()
    assert r["methods"]["diayn"]["runs"][0]["waypoint_done"] is None
    assert r["methods"]["metra"]["runs"][0]["log_q"] is None
    md = open(report).read()
    assert md.startswith(f"# SAGS, DIAYN and METRA in one harness\n\n- **amoeba**: Made by "
                         f"`{prov['command']}` at commit `{prov['commit']}` on {prov['date']}, "
                         f"{os.cpu_count()} cores")
    assert "; eval seed 0 (SAGS, DIAYN, METRA).\n" in md
    for row in ("| SAGS |", "| DIAYN |", "| METRA |", "*random actions*", "*DIAYN untrained*",
                "best of K", "![random-skill paths, amoeba](figures/compare_amoeba.png)",
                "Note (SAGS, DIAYN, METRA): a tiny budget"):
        assert row in md
    assert os.path.getsize(tmp_path / "res" / "figures" / "compare_amoeba.png") > 5000


@pytest.mark.parametrize("argv, message", [
    (["--methods", "sags,dads"], "unknown methods dads; allowed: sags, diayn, metra"),
    (["--seeds", "0"], "--seeds 0 is out of range"),
    (["--set", "method=diayn"], "compare varies the method"),
    (["--env", "pong"], "env: unknown env 'pong'"),
    (["--report", "{tmp}/table.txt"], "must name a Markdown file"),
])
def test_compare_bad_input_writes_nothing(tmp_path, capsys, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    out = str(tmp_path / "runs")
    code = main(["compare", "--out", out, "--report", str(tmp_path / "r" / "C.md"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not os.path.exists(out) and not os.path.exists(tmp_path / "r")


def test_train_method_flag_and_resume_refusal(tmp_path, capsys):
    code = main(["train", "--method", "dads", "--out", str(tmp_path / "x")])
    assert code == 2 and "method: 'dads' is not allowed" in capsys.readouterr().err
    code = main(["train", "--resume", str(tmp_path), "--method", "metra"])
    assert code == 2 and "--method cannot be used with --resume" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("method", ["sags", "diayn", "metra"])
def test_short_run_beats_untrained_on_coverage(method):
    """The Amoeba defaults (8 skills) at the comparison's budget, 50 iterations, without
    stopping: coverage of 64 random skills from the method's prior above the same eval of
    the agent at initialisation. (At 20 iterations DIAYN was not yet there: 0.29 against
    0.2575 for seed 3.)"""
    cfg = sags_brax.Config(method=method, stop_every=0, seed=3)
    assert cfg.iterations == 50
    agent = sags_brax.train(cfg, progress=False, evaluate_at_end=False)
    ev = sags_brax.evaluate(agent, seed=7)
    assert ev["coverage"] > ev["untrained"]["coverage"] + 0.05, (ev["coverage"],
                                                                 ev["untrained"]["coverage"])


class _Trained:
    """What compare reads of a trained agent, for a call that trains nothing."""
    error = None
    spec = type("Spec", (), {"bounds": ((-1.0, -1.0), (1.0, 1.0))})()


def _evaluate(agent, seed, chance=True):
    ev = {"coverage": 0.5, "goal_rule": "planner", "seed": seed}
    if chance:
        ev.update(random_policy={"coverage": 0.1}, untrained={"coverage": 0.2})
    return ev


def test_python_call_writes_under_its_out_and_only_when_done(tmp_path, monkeypatch):
    """sags_brax.compare from Python writes COMPARE.md and compare.json under its own
    ``out`` (the command line passes results/COMPARE.md), once every method is done: a
    call killed after its first method leaves no partial table."""
    cmp = importlib.import_module("sags_brax.compare")  # the module, not the function

    monkeypatch.chdir(tmp_path)  # a relative results/ would land here
    trained = []

    def sweep(cfg, out, seeds, **kw):
        if cfg.method == kill:
            raise KeyboardInterrupt
        trained.append(cfg.method)
        return ["seed0"], [_Trained()]

    monkeypatch.setattr(cmp, "sweep", sweep)
    monkeypatch.setattr(cmp, "evaluate", _evaluate)
    monkeypatch.setattr(cmp, "run_page", lambda *a, **k: None)  # no run dirs
    out = tmp_path / "runs"
    kill = "diayn"
    with pytest.raises(KeyboardInterrupt):
        sags_brax.compare("amoeba", str(out), seeds=1, progress=False)
    assert trained == ["sags"] and not os.path.exists(out / "COMPARE.md")
    assert not os.path.exists(out / "compare.json")
    kill = None
    res = sags_brax.compare("amoeba", str(out), seeds=1, progress=False)
    assert set(res["methods"]) == {"sags", "diayn", "metra"}
    assert set(json.load(open(out / "compare.json"))["amoeba"]["methods"]) == set(res["methods"])
    md = (out / "COMPARE.md").read_text()
    assert "| SAGS |" in md and "| METRA |" in md and "a call from Python" in md
    assert not os.path.exists(tmp_path / "results")


def test_provenance_paths_relative_to_the_project():
    """A path inside the folder the command ran in is written relative to it; one
    outside (a temporary folder) is dropped with its flag."""
    from sags_brax.provenance import relative_paths

    words = ["sags-brax", "compare", "--env", "reacher", "--out", "/tmp/exp/compare",
             "--report=/work/p/results/COMPARE.md", "--set", "lr=1e-3", "--config",
             "/work/p/my.json", "--quiet"]
    assert relative_paths(words, root="/work/p") == [
        "sags-brax", "compare", "--env", "reacher", "--report=results/COMPARE.md", "--set",
        "lr=1e-3", "--config", "my.json", "--quiet"]
    assert relative_paths(["--out=/elsewhere/x", "runs/a"], root="/work/p") == ["runs/a"]


def test_report_merges_methods_of_one_budget(tmp_path):
    from sags_brax.compare_report import write_report

    def result(method, env_steps, command=None):
        summary = {"runs": 1, "diverged": 0, "coverage": 0.5, "coverage_std": 0.0}
        prov = None if command is None else {
            "command": command, "commit": "b" * 40, "date": "2026-12-20T10:00:00+00:00",
            "cores": 16, "devices": ["cuda:0"],
            "eval_seeds": {method: [0]}}
        return {"env": "amoeba", "seeds": 1, "eval_seed": 0, "env_steps": env_steps,
                "bounded": True, "methods": {method: {
                    "runs": [{"member": "seed0", "coverage": 0.5}], "summary": summary,
                    "train_wall_s": 1.0, "chance": None, "note": None, "provenance": prov}}}

    report = str(tmp_path / "C.md")
    write_report(result("sags", 10, "sags-brax compare --methods sags"), report)
    # the same budget: joins, each method with the command that made it
    write_report(result("metra", 10, "sags-brax compare --methods metra --seed 0"), report)
    store = tmp_path / "compare.json"
    amoeba = json.load(open(store))["amoeba"]
    assert set(amoeba["methods"]) == {"sags", "metra"}
    assert [(p["command"], p["methods"], p["eval_seeds"]) for p in amoeba["provenance"]] == [
        ("sags-brax compare --methods sags", ["sags"], {"sags": [0]}),
        ("sags-brax compare --methods metra --seed 0", ["metra"], {"metra": [0]})]
    md = open(report).read()
    assert "- **amoeba** (SAGS): Made by `sags-brax compare --methods sags` at commit" in md
    assert "- **amoeba** (METRA): Made by `sags-brax compare --methods metra --seed 0`" in md
    write_report(result("diayn", 20), report)  # another budget: replaces
    amoeba = json.load(open(store))["amoeba"]
    assert set(amoeba["methods"]) == {"diayn"} and amoeba["provenance"] == []
    md = open(report).read()
    assert "| DIAYN | 0.50 |" in md and "| SAGS |" not in md and "1 seed per method" in md
    assert "- **amoeba**: Made by: not recorded" in md  # a record from before provenance

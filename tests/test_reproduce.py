"""``sags-brax reproduce``: verdicts (the trained runs' and the untrained agent's, by one
rule), tables and the report from known numbers, the provenance every results file keeps,
argument checks, and (slow) one tiny end-to-end run."""

import argparse
import datetime
import json
import os
import re
import subprocess

import pytest

from sags_brax.cli import main
from sags_brax.commands import reproduce as rp
from sags_brax.compare_report import NAMES
from sags_brax.provenance import command_line, provenance, provenance_line, source_commit

COMMIT = re.compile(r"([0-9a-f]{40}(-dirty)?|unknown)")


def record(seed, n, *, angle=88.0, align=12.0, mono=0.95, err=8.0, coverage=0.8, hit=0.95,
           end=0.9, waypoints=0.9, dups=(), distinct=6, change=0.001, sweep=(0.8, 0.95, 0.4)):
    geo = {"alignment": {"mean_deg": align},
           "composition": {"monotone_fraction": mono, "mean_error_deg": err, "scored": 3,
                           "ambiguous": 1,
                           "cases": [{"i": 0, "j": 1, "ambiguous": False,
                                      "monotone_fraction": mono, "mean_error_deg": err}]},
           "direction_similarity": {"max_abs_cos": 0.99, "min_line_angle_deg": 3.0,
                                    "near_duplicates": [list(p) for p in dups],
                                    "distinct_directions": distinct},
           "field_correlation_max": 0.9}
    if n == 2:
        geo["gradient_angle"] = {"mean_deg": angle}
    return {"seed": seed, "train_wall_time": 60.0 + seed,
            "eval": {"log_q": 0.5, "coverage": coverage, "goal_hit": hit, "goal_end": end,
                     "goal_steps": 40.0, "waypoint_done": waypoints},
            "geometry": geo, "log_q_trend": {"final": 0.5, "change": change},
            "sweep": {a: {"goal_hit": h, "goal_end": h} for a, h in
                      zip(("0", "0.01", "0.25"), sweep, strict=True)}}


# an agent as initialised: chance-level numbers, fails every claim but the near-duplicates
CHANCE = dict(angle=40.0, align=85.0, mono=0.3, err=50.0, coverage=0.19, hit=0.0, end=0.0,
              waypoints=0.0, dups=[(0, 1)] * 9, distinct=2, sweep=(0.0, 0.0, 0.3))


def results(untrained2=None, untrained8=None, **kw8):
    runs2 = [record(s, 2) for s in range(3)]
    runs8 = [record(s, 8, **kw8) for s in range(3)]
    res = {"runs": {"2": runs2, "8": runs8}, "skills": [2, 8], "seeds": [0, 1, 2],
           "untrained": {"2": record(0, 2, **{**CHANCE, **(untrained2 or {})}),
                         "8": record(0, 8, **{**CHANCE, **(untrained8 or {})})},
           "figures": {}, "overrides": {"env": "amoeba"}, "argv": ["--seeds", "3"],
           "started": "now", "wall_time_s": 600.0,
           "machine": {"platform": "test", "cpus": 2, "jax": "x"},
           "provenance": {"command": "sags-brax reproduce --seeds 3", "commit": "a" * 40,
                          "date": "2026-12-20T10:00:00+00:00", "cores": 16,
                          "devices": ["cuda:0"],
                          "eval_seeds": {"n = 2": [1000, 1001, 1002],
                                         "n = 8": [1000, 1001, 1002],
                                         "untrained n = 2": [1000],
                                         "untrained n = 8": [1000]}},
           "config": {"env": "amoeba", "iterations": 10, "num_envs": 32,
                      "episode_length": 200}}
    res["claims"] = rp.claims(res)
    return res


def verdicts(res):
    return {(c["figure"], c["claim"][:30]): c["verdict"] for c in res["claims"]}


def claim(res, figure, text):
    (c,) = [c for c in res["claims"] if c["figure"] == figure and text in c["claim"]]
    return c


def test_good_numbers_support_the_claims():
    res = results(dups=[(2, 5)])
    v = verdicts(res)
    # the untrained encoder has near-duplicate skills too: that claim is not shown
    dup = claim(res, "Fig. 8", "nearly identical")
    assert dup["trained_verdict"] == "supported" and dup["untrained_verdict"] == "supported"
    assert dup["verdict"].startswith("not shown (the untrained agent also passes")
    rest = {k: x for k, x in v.items() if k != ("Fig. 8", dup["claim"][:30])}
    assert all(x in ("supported", "converged") for x in rest.values()), v


def test_a_claim_the_untrained_agent_passes_is_not_shown():
    # coverage: trained 0.8 (supported); the untrained agent's decides the verdict
    for u, verdict in ((0.8, "not shown (the untrained agent also passes; trained: "
                             "supported)"),
                       (0.6, "supported (the untrained agent: partly supported)"),
                       (0.19, "supported")):
        c = claim(results(untrained8={"coverage": u}), "Fig. 4", "64 random skills")
        assert c["verdict"] == verdict, (u, c)
        assert c["trained_verdict"] == "supported"
        assert c["untrained"] == f"coverage {u:.2f}"
    # whatever the trained runs score: failing runs, a passing untrained agent
    c = claim(results(waypoints=0.1, untrained8={"waypoints": 0.9}), "Fig. 7", "waypoints")
    assert c["trained_verdict"] == "NOT supported" and c["untrained_verdict"] == "supported"
    assert c["verdict"] == ("not shown (the untrained agent also passes; trained: NOT "
                            "supported)")
    # a two-threshold rule (Fig. 1's angle at n = 2): the untrained agent's 80° passes it
    c = claim(results(untrained2={"angle": 80.0}), "Fig. 1", "orthogonal")
    assert c["verdict"].startswith("not shown") and c["untrained"] == "mean angle 80.0°"
    assert claim(results(), "Fig. 1", "orthogonal")["verdict"] == "supported"
    # no untrained measurement of training's convergence: the trained verdict stands
    for n in (2, 8):
        c = claim(results(change=0.2), f"training, n = {n}", "converged")
        assert c["untrained_verdict"] is None and c["untrained"].startswith(
            "no untrained reference")
    assert claim(results(change=0.2), "training, n = 8", "")["verdict"].startswith("NOT")
    assert claim(results(), "training, n = 8", "")["verdict"] == "converged"
    # no untrained record at all (a metrics.json from before): no reference either
    res = results()
    res["untrained"] = {}
    c = [c for c in rp.claims(res) if c["figure"] == "Fig. 4"][0]
    assert c["verdict"] == "supported" and c["untrained"] == "no untrained reference"


@pytest.mark.parametrize("kw", [{}, dict(CHANCE), dict(coverage=0.6, mono=0.8, err=20.0,
                                                      hit=0.7, end=0.5, waypoints=0.6,
                                                      angle=65.0, align=40.0)])
def test_one_rule_grades_trained_and_untrained_alike(kw):
    """The untrained agent given the trained runs' numbers gets their verdict, claim by
    claim: each claim's thresholds are one rule, not a copy per agent."""
    res = results(**kw)
    runs2 = [record(s, 2, **kw) for s in range(3)]
    res["runs"]["2"] = runs2
    res["untrained"] = {"2": runs2[0], "8": res["runs"]["8"][0]}
    graded = [c for c in rp.claims(res) if c["untrained_verdict"] is not None]
    assert len(graded) == len(res["claims"]) - 2  # all but the two convergence claims
    for c in graded:
        assert c["untrained_verdict"] == c["trained_verdict"], c


def test_bad_numbers_are_reported_as_unsupported():
    res = results(coverage=0.3, mono=0.5, err=40.0, waypoints=0.1, distinct=2,
                  sweep=(0.9, 0.5, 0.8), change=0.2)
    bad = {k for k, x in verdicts(res).items() if x.startswith("NOT")}
    figs = {k[0] for k in bad}
    assert {"Fig. 4", "Fig. 5", "Fig. 7", "Fig. 8", "Fig. 6", "training, n = 8"} == figs
    assert not any(f in figs for f in ("Fig. 1", "Fig. 3"))
    # no near-duplicate pairs in any seed: the paper's n = 8 claim is not supported, and
    # as the untrained agent passes it (9 pairs), not shown either way
    dup = claim(res, "Fig. 8", "nearly identical")
    assert dup["trained_verdict"] == "NOT supported" and dup["untrained"] == "9 pairs"
    assert dup["verdict"].startswith("not shown")


def test_table_has_mean_and_untrained_rows():
    t = rp.table(results(), 8)
    lines = t.splitlines()
    assert lines[0].startswith("| seed | train (s) | log q")
    assert len(lines) == 2 + 3 + 2
    assert lines[-2].startswith("| **mean ± std** | 61 ± 1 | 0.500 ± 0.000")
    assert lines[-1].startswith("| untrained | - |")
    assert "grad angle" in rp.table(results(), 2) and "grad angle" not in t


def test_report_is_written(tmp_path):
    path = rp.write_report(results(coverage=0.2, dups=[(2, 5)]), str(tmp_path))
    text = open(path).read()
    assert text.startswith("# SAGS reproduction report\n\nMade by `sags-brax reproduce "
                           f"--seeds 3` at commit `{'a' * 40}` on 2026-12-20T10:00:00+00:00, "
                           "16 cores (JAX devices: cuda:0); eval seeds 1000, 1001, 1002 "
                           "(n = 2, n = 8); 1000 (untrained n = 2, untrained n = 8).\n")
    assert "### n = 2" in text and "### n = 8" in text
    assert "Claims the numbers do not support:" in text and "- Fig. 4" in text
    assert "| figure | claim | measured | untrained | verdict |" in text
    row = [ln for ln in text.splitlines() if ln.startswith("| Fig. 4 |")][0]
    assert row.endswith("| coverage 0.19: NOT supported | **NOT supported** (supported if "
                        ">= 0.75, partly if >= 0.5) |"), row
    row = [ln for ln in text.splitlines() if "nearly identical" in ln][0]
    assert ("| 9 pairs: supported | **not shown (the untrained agent also passes; "
            "trained: supported)** (") in row
    assert ("Claims not shown (the untrained agent passes them too):\n\n- Fig. 8: n = 8: "
            "some of the skills converged to being nearly identical (trained: supported).\n"
            in text)
    assert "no untrained reference (an untrained agent has no training curve)" in text
    # a metrics.json from before provenance was kept still makes a report
    res = results()
    del res["provenance"]
    text = open(rp.write_report(res, str(tmp_path))).read()
    assert "Made by: not recorded" in text


def test_provenance_records_how_a_file_was_made():
    before = datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0)
    p = provenance("sags-brax compare --env planar --seeds 3", {"sags": [0, 0, 0]})
    after = datetime.datetime.now(datetime.timezone.utc)
    assert {"command", "argv", "commit", "date", "cores", "devices",
            "eval_seeds"} <= set(p)
    assert p["command"] == "sags-brax compare --env planar --seeds 3"
    assert COMMIT.fullmatch(p["commit"]), p["commit"]
    # this checkout is a git repository (where git is installed): its HEAD
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                          cwd=os.path.dirname(rp.__file__))
    if head.returncode == 0:
        assert p["commit"].split("-")[0] == head.stdout.strip()
    date = datetime.datetime.fromisoformat(p["date"])
    assert date.utcoffset() == datetime.timedelta(0) and before <= date <= after
    assert p["cores"] == os.cpu_count()
    assert p["devices"] and all(isinstance(d, str) and d for d in p["devices"])
    assert p["eval_seeds"] == {"sags": [0, 0, 0]}
    json.dumps(p)  # it goes into a JSON file as it is
    line = provenance_line(p, NAMES)
    assert line.startswith("Made by `sags-brax compare --env planar --seeds 3` at commit `"
                           f"{p['commit']}` on {p['date']}, {os.cpu_count()} cores")
    assert line.endswith("; eval seed 0 (SAGS).")


def _git(repo, *args):
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=repo,
                   check=True, capture_output=True)


def test_source_commit_clean_dirty_and_unknown(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    pkg = repo / "pkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("x = 1\n")
    try:
        _git(repo, "init", "-q")
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("no git here")
    _git(repo, "add", ".")
    _git(repo, "commit", "-q", "-m", "one")
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True,
                          text=True, check=True).stdout.strip()
    assert source_commit(str(pkg)) == head
    (pkg / "new.py").write_text("")  # an untracked file does not change the source
    assert source_commit(str(pkg)) == head
    (pkg / "__init__.py").write_text("x = 2\n")  # a tracked one does
    assert source_commit(str(pkg)) == head + "-dirty"
    # a package folder the repository does not track (an ignored installed copy)
    other = repo / "venv" / "pkg"
    other.mkdir(parents=True)
    (other / "__init__.py").write_text("")
    assert source_commit(str(other)) == "unknown"
    assert source_commit(str(tmp_path)) == "unknown"  # no repository
    monkeypatch.setenv("PATH", str(tmp_path / "nowhere"))  # no git
    assert source_commit(str(pkg)) == "unknown"


def test_command_line_as_run_or_rebuilt():
    args = argparse.Namespace(command="compare", no_compile_cache=False, env="planar",
                              seeds=3, note="two words", quiet=True, force=False,
                              set=["a=1", "b=2"], iterations=None)
    run = ["/x/.venv/bin/sags-brax", "compare", "--env", "planar", "--seeds", "3"]
    assert command_line(args, run) == "sags-brax compare --env planar --seeds 3"
    run = ["/x/sags_brax/cli.py", "--no-compile-cache", "compare", "--note", "a b"]
    assert command_line(args, run) == ("sags-brax --no-compile-cache compare --note "
                                           "'a b'")
    # another program (pytest calling cli.main with a list): rebuilt from the arguments
    for argv in (["/x/pytest", "-q", "tests"], ["/x/pytest", "compare"]):
        assert command_line(args, argv) == (
            "sags-brax compare --env planar --seeds 3 --note 'two words' --quiet --set a=1 "
            "--set b=2")


def test_eval_seeds_are_read_from_each_eval():
    res = results()
    for n, runs in res["runs"].items():
        for r in runs:
            r["eval"]["seed"] = 1000 + r["seed"] + int(n)
        res["untrained"][n]["eval"]["seed"] = 1000 + int(n)
    assert rp.eval_seeds(res) == {"n = 2": [1002, 1003, 1004], "n = 8": [1008, 1009, 1010],
                                  "untrained n = 2": [1002], "untrained n = 8": [1008]}


def test_log_q_trend():
    recs = [{"log_q": v} for v in [0.0] * 10 + [0.5] * 10]
    tr = rp.log_q_trend(recs)
    assert tr["final"] == 0.5 and tr["change"] == pytest.approx(0.0)
    recs = [{"log_q": float(i)} for i in range(20)]
    assert rp.log_q_trend(recs)["change"] == pytest.approx(2.0)


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "0"], "malformed --seeds"),
    (["--seeds", "1,1"], "distinct"),
    (["--skills", "a"], "malformed --skills"),
    (["--set", "skills=3"], "use --skills"),
    (["--set", "nope=1"], "unknown config key"),
    (["--formats", "gif"], "unknown format"),
])
def test_bad_arguments(capsys, argv, message):
    assert main(["reproduce", *argv]) == 2
    assert message in capsys.readouterr().err


def test_seed_parsing():
    assert rp.parse_seeds("3") == [0, 1, 2]
    assert rp.parse_seeds("0,4,7") == [0, 4, 7]
    assert rp.parse_seeds("7,") == [7]


TINY = ["num_envs=8", "episode_length=50", "buffer_size=800", "q_updates=10",
        "batch_size=32", "encoder_batch_size=50", "checkpoint_every=1"]


@pytest.mark.slow
def test_tiny_reproduce_end_to_end(tmp_path, capsys):
    out, runs = tmp_path / "results", tmp_path / "runs"
    argv = ["reproduce", "--seeds", "1", "--skills", "2", "--iterations", "2", "--out",
            str(out), "--runs", str(runs), "--quiet", "--formats", "png"]
    for t in TINY:
        argv += ["--set", t]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "[reproduce" in err and "done in" in err
    res = json.loads((out / "metrics.json").read_text())
    prov = res["provenance"]
    assert prov["command"].startswith("sags-brax reproduce --seeds 1 --skills 2")
    assert COMMIT.fullmatch(prov["commit"]) and prov["cores"] == os.cpu_count()
    # the trainer's final eval is at config.seed + 1000, the untrained agent's too
    assert prov["eval_seeds"] == {"n = 2": [1000], "untrained n = 2": [1000]}
    assert all(c["untrained_verdict"] is not None or c["untrained"].startswith(
        "no untrained reference") for c in res["claims"])
    run = res["runs"]["2"][0]
    assert run["eval"]["log_q"] is not None and "gradient_angle" in run["geometry"]
    assert os.path.isfile(out / "figures" / "seed0" / "fig1_latent_field_n2.png")
    assert os.path.isfile(out / "figures" / "training_curves_n2.png")
    report = (out / "REPORT.md").read_text()
    assert report.splitlines()[2].startswith(f"Made by `{prov['command']}` at commit "
                                             f"`{prov['commit']}` on {prov['date']}")
    assert "![Fig. 1](figures/seed0/fig1_latent_field_n2.png)" in report
    # a second call reuses the finished run
    assert main(argv + ["--reuse", "--no-figures"]) == 0
    assert "reusing the finished run" in capsys.readouterr().err


def test_claims_state_the_runs_own_protocol_and_cells():
    """The measured texts come from the env's protocol and the runs' evals, not Amoeba's
    numbers: the reacher plans 50 steps at alpha 1; 300 of 0.75 is 400 cells; a straight
    line's steps where the eval gives them."""
    res = results()
    for r in res["runs"]["8"]:
        r["eval"].update(coverage=0.75, coverage_cells=300, goal_steps_straight=31.4)
    res["claims"] = rp.claims(res)
    assert claim(res, "Fig. 4", "visit")["measured"].startswith(
        "coverage of the 400 cells 0.75")
    plans = claim(res, "Fig. 6", "stops there")["measured"]
    assert plans.startswith("50 random goals, 400 steps, alpha 0.01: reached")
    assert plans.endswith("(a straight line needs about 31)")
    res["config"]["env"] = "reacher"
    for r in res["runs"]["8"]:
        del r["eval"]["goal_steps_straight"]
    res["claims"] = rp.claims(res)
    plans = claim(res, "Fig. 6", "stops there")["measured"]
    assert plans.startswith("50 random goals, 50 steps, alpha 1:") and "straight" not in plans

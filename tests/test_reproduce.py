"""``sags-brax reproduce``: verdicts, tables and the report from known numbers, argument
checks, and (slow) one tiny end-to-end run."""

import json
import os

import pytest

from sags_brax.cli import main
from sags_brax.commands import reproduce as rp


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


def results(**kw8):
    runs2 = [record(s, 2) for s in range(3)]
    runs8 = [record(s, 8, **kw8) for s in range(3)]
    res = {"runs": {"2": runs2, "8": runs8}, "skills": [2, 8], "seeds": [0, 1, 2],
           "untrained": {"2": record(0, 2, angle=40, align=85),
                         "8": record(0, 8, dups=[(0, 1)] * 9)},
           "figures": {}, "overrides": {"env": "amoeba"}, "argv": ["--seeds", "3"],
           "started": "now", "wall_time_s": 600.0,
           "machine": {"platform": "test", "cpus": 2, "jax": "x"},
           "config": {"env": "amoeba", "iterations": 10, "num_envs": 32,
                      "episode_length": 200}}
    res["claims"] = rp.claims(res)
    return res


def verdicts(res):
    return {(c["figure"], c["claim"][:30]): c["verdict"] for c in res["claims"]}


def test_good_numbers_support_the_claims():
    res = results(dups=[(2, 5)])
    v = verdicts(res)
    assert all(x in ("supported", "converged") for x in v.values()), v


def test_bad_numbers_are_reported_as_unsupported():
    res = results(coverage=0.3, mono=0.5, err=40.0, waypoints=0.1, distinct=2,
                  sweep=(0.9, 0.5, 0.8), change=0.2)
    bad = {k for k, x in verdicts(res).items() if "NOT" in x}
    figs = {k[0] for k in bad}
    assert {"Fig. 4", "Fig. 5", "Fig. 7", "Fig. 8", "Fig. 6", "training, n = 8"} <= figs
    assert not any(f in figs for f in ("Fig. 1", "Fig. 3"))
    # no near-duplicate pairs in any seed: the paper's n = 8 claim is not supported
    dup = [c for c in res["claims"] if "nearly identical" in c["claim"]][0]
    assert "NOT" in dup["verdict"] and "untrained: 9 pairs" in dup["measured"]


def test_table_has_mean_and_untrained_rows():
    t = rp.table(results(), 8)
    lines = t.splitlines()
    assert lines[0].startswith("| seed | train (s) | log q")
    assert len(lines) == 2 + 3 + 2
    assert lines[-2].startswith("| **mean ± std** | 61 ± 1 | 0.500 ± 0.000")
    assert lines[-1].startswith("| untrained | - |")
    assert "grad angle" in rp.table(results(), 2) and "grad angle" not in t


def test_report_is_written(tmp_path):
    path = rp.write_report(results(coverage=0.2), str(tmp_path))
    text = open(path).read()
    assert text.startswith("# SAGS reproduction report")
    assert "### n = 2" in text and "### n = 8" in text
    assert "Claims the numbers do not support:" in text and "- Fig. 4" in text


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
    run = res["runs"]["2"][0]
    assert run["eval"]["log_q"] is not None and "gradient_angle" in run["geometry"]
    assert os.path.isfile(out / "figures" / "seed0" / "fig1_latent_field_n2.png")
    assert os.path.isfile(out / "figures" / "training_curves_n2.png")
    report = (out / "REPORT.md").read_text()
    assert "![Fig. 1](figures/seed0/fig1_latent_field_n2.png)" in report
    # a second call reuses the finished run
    assert main(argv + ["--reuse", "--no-figures"]) == 0
    assert "reusing the finished run" in capsys.readouterr().err

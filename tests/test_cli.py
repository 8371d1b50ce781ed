"""The CLI: bad input gets one clear line and a non-zero exit, never a traceback."""

import json
import os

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
    (["plan", "--run", "{run}", "--goal", "0.5"], "malformed goal '0.5': expected x,y"),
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


def test_refuses_existing_out_unless_forced(capsys, tmp_path, tiny_run):
    code, _, err = run_cli(capsys, "train", "--out", tiny_run, "--iterations", "1")
    assert code == 2 and "already exists; use --resume" in err


def test_plan_and_eval_work(capsys, tiny_run, tmp_path):
    code, out, _ = run_cli(capsys, "plan", "--run", tiny_run, "--goal", "-0.5,0.3",
                           "--max-steps", "20", "--out", str(tmp_path / "p.json"))
    assert code == 0
    res = json.loads(out)
    assert res["steps"] == 20 and isinstance(res["arrived"], bool)
    assert len(json.load(open(tmp_path / "p.json"))["xy"]) == 21
    code, out, _ = run_cli(capsys, "plan", "--run", tiny_run, "--waypoints",
                           "0.1,0.1 -0.2,0.3", "--max-steps", "10")
    assert code == 0 and json.loads(out)["steps"] == 10


def test_train_help_documents_every_field(capsys):
    from sags_brax.config import Config

    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = capsys.readouterr().out
    for name, value in Config().to_dict().items():
        if name != "version":
            assert name in out and repr(value) in out

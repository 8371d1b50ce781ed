"""SAGS against DIAYN and METRA in one harness (``sags-brax compare``).

``compare(env, out)`` trains every method of ``methods`` on ``env`` with the same config
but for the method (``Config.for_env(env, method=m, **changes)``: the same env-step budget,
agent, networks and seeds; the fields a method's defaults resolve differ, as does a value
the env measured for one method, e.g. SAGS's survival reward on the Ant), each method's
seeds as one program (``sags_brax.sweep``), then evaluates every run with the same
protocol (``sags_brax.evaluation``, eval seed ``eval_seed``) and writes:

    <out>/<env>/<method>/<member>/  normal run directories
    <report dir>/compare.json       every env compared so far, keyed by env (a later
                                    command's methods join an env's, same budget)
    <report>                        COMPARE.md: a table per env, mean and spread over seeds
    <report dir>/figures/compare_<env>.png   random-skill paths, one panel per method

``report`` defaults to ``<out>/COMPARE.md``: a call from Python writes under its own
``out``; ``sags-brax compare`` passes ``results/COMPARE.md``, where the committed results
are. The report and ``compare.json`` are written once, when every method is evaluated: a
call killed before then leaves the runs of the methods it finished and no partial table.

What each method's goal row means differs and the table says so: SAGS and METRA plan
zero-shot by their own rule; DIAYN has no planner, so its row is best-of-K (each skill
rolled out, the one ending nearest the goal kept). Coverage and the chance rows (uniformly
random actions; each method's untrained agent) are measured the same way for all.

The report is written by ``sags_brax.compare_report``. Every results file records how it
was made (``sags_brax.provenance``, shared with ``sags-brax train`` and ``reproduce``):
the command line, the source tree's commit, the date, the core count, the JAX devices
and the eval seeds. ``compare.json``
keeps it per method (``methods[m]["provenance"]``, as one command may have run only some
of an env's methods) and, per env, the distinct ones with the methods each made
(``provenance``).
"""

from __future__ import annotations

import os
import sys
import time

from sags_brax.compare_report import ROW_KEYS, check_report, write_report
from sags_brax.config import Config
from sags_brax.errors import InputError
from sags_brax.evaluation import evaluate
from sags_brax.methods import METHODS
from sags_brax.provenance import provenance
from sags_brax.report import report as write_page
from sags_brax.rundir import RunDir
from sags_brax.stats import mean_std
from sags_brax.sweep import members, sweep


def configs(env: str, methods=METHODS, **changes):
    """``{method: Config}`` for ``env`` that differ only in the method (and the fields its
    defaults, and the env's for it, resolve); refuses methods outside ``METHODS`` and
    budgets that differ."""
    methods = tuple(methods)
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods or len(set(methods)) != len(methods):
        raise InputError(f"methods {list(methods)!r}: each must be one of "
                         f"{', '.join(METHODS)}, given once")
    if "method" in changes:
        raise InputError("the method is what compare varies; do not set it")
    changes.setdefault("stop_every", 0)  # the same budget: no method stops when done,
    changes.setdefault("max_minutes", None)  # nor when its time is spent
    cfgs = {m: Config.for_env(env, method=m, **changes) for m in methods}
    budgets = {env_steps(c) for c in cfgs.values()}
    assert len(budgets) == 1, budgets  # only method-dependent fields may differ
    return cfgs


def env_steps(config) -> int:
    return config.iterations * config.num_envs * config.episode_length


def compare(env: str, out: str = "runs/compare", *, methods=METHODS, seeds: int = 3,
            report: str | None = None, eval_seed: int = 0,
            force: bool = False, progress: bool = True, note: str | None = None,
            command: str | None = None, **changes) -> dict:
    """Train and evaluate every method on ``env`` (module doc); returns this env's result
    (what ``compare.json`` holds under ``env``) and writes ``report`` (default
    ``<out>/COMPARE.md``) once every method is done. ``changes``: config fields for every
    method (e.g. ``iterations=10``); ``note``: a line on how these methods were run (e.g.
    what else shared the machine), printed with their rows; ``command``: the command line
    that called this, for the provenance every method's record keeps (``provenance``)."""
    cfgs = configs(env, methods, **changes)
    for cfg in cfgs.values():
        members(cfg, seeds)  # every check before anything is written
    report = os.path.join(out, "COMPARE.md") if report is None else report
    check_report(report)
    prov = provenance(command)  # the commit and date the runs start from
    result = {"env": env, "seeds": seeds, "eval_seed": eval_seed,
              "env_steps": env_steps(next(iter(cfgs.values()))), "methods": {}}
    for m, cfg in cfgs.items():
        _say(progress, f"compare {env}: training {m} ({seeds} seed"
                       f"{'s in one program' if seeds > 1 else ''}, {cfg.iterations} "
                       "iterations)")
        t0 = time.perf_counter()
        names, agents = sweep(cfg, os.path.join(out, env, m), seeds=seeds, force=force,
                              progress=progress, evaluate_at_end=False)
        wall = time.perf_counter() - t0
        result["bounded"] = agents[0].spec.bounds is not None  # coverage: fraction or count
        _say(progress, f"compare {env}: evaluating {m}")
        t1 = time.perf_counter()
        runs, chance = [], None
        for k, agent in enumerate(agents):
            if agent.error:
                runs.append({"member": names[k], "error": agent.error})
                continue
            ev = evaluate(agent, eval_seed, chance=chance is None)
            run_dir = os.path.join(out, env, m, names[k])
            run_page(run_dir, ev, prov)
            if chance is None:
                chance = {"random_policy": ev.pop("random_policy"),
                          "untrained": ev.pop("untrained")}
            runs.append({"member": names[k], **{key: ev.get(key) for key in ROW_KEYS},
                         "goal_rule": ev.get("goal_rule"), "eval_seed": ev.get("seed"),
                         "run_dir": run_dir})
        # the eval seed each run was evaluated at (the chance rows: the first run's)
        prov["eval_seeds"][m] = [r.get("eval_seed") for r in runs if "error" not in r]
        result["methods"][m] = {
            "runs": runs, "summary": summarise(runs), "train_wall_s": round(wall, 1),
            "note": note, "provenance": prov,
            "eval_wall_s": round(time.perf_counter() - t1, 1), "chance": chance,
            "config": cfg.to_dict()}
    write_report(result, report)  # once, with every method: no partial table
    return result


def run_page(run_dir: str, ev: dict, prov: dict) -> None:
    """Keep a compared run's eval and provenance in its directory and write its page
    (``sags_brax.report``, without figures or video: cheap), which COMPARE.md links."""
    run = RunDir(run_dir)
    run.write_eval(ev)
    run.add_provenance({k: v for k, v in prov.items() if k != "eval_seeds"})
    write_page(run_dir, figures=False, video=False)


def summarise(runs: list[dict]) -> dict:
    """Mean and spread (``stats.mean_std``: the sample std) over seeds of each of
    ``ROW_KEYS``, and how many runs they rest on."""
    ok = [r for r in runs if "error" not in r]
    out = {"runs": len(ok), "diverged": len(runs) - len(ok)}
    for k in ROW_KEYS:
        vals = [r[k] for r in ok if r.get(k) is not None]
        if vals:
            out[k], out[k + "_std"] = mean_std(vals)
    return out


def _say(progress: bool, text: str) -> None:
    if progress:
        print(text, file=sys.stderr, flush=True)



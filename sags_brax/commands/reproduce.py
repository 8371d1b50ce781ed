"""``sags-brax reproduce``: the paper's experiments over several seeds, in one report.

For n = 2 and n = 8 skills on Amoeba and each seed: train with the ``Config`` defaults
(``--iterations`` and ``--set`` change them), evaluate (``sags_brax.evaluation``: log q,
coverage, goal reaching, waypoint tours), measure the skill geometry
(``sags_brax.composition``: gradient angles, near-duplicate skills, skill/gradient
alignment, composition) and closed-loop planning at three temperatures, and draw every
figure. An untrained agent of each n is measured the same way, as the chance level.
Writes ``OUT/REPORT.md`` (tables per seed with mean +- std, the paper's claims with the
measurement and a verdict, the figures), ``OUT/metrics.json`` (every number) and
``OUT/figures/``. Runs go to ``--runs`` (default ``runs/reproduce``, not committed).
Both files record how they were made (``provenance``: the command line, the commit, the
date, the core count, the JAX devices and every run's eval seed). Each claim is graded for
the trained runs and for the untrained agent by the same rule: one the untrained agent
passes too is "not shown".
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import sys
import time

import jax
import numpy as np

from sags_brax import batched, envs
from sags_brax.agent import load, untrained
from sags_brax.commands.args import UsageError, split_cores
from sags_brax.commands.figures import ALLOWED_FORMATS, parse_list

# The report is written by two modules beside this one (this one trains, measures and
# draws): the claims and their verdicts, and the tables and REPORT.md. Their public names
# are re-exported here.
from sags_brax.commands.reproduce_claims import claims  # noqa: F401
from sags_brax.commands.reproduce_report import table, write_report  # noqa: F401
from sags_brax.composition import skill_geometry
from sags_brax.config import DEFAULT_Q_UPDATES, Config, parse_override
from sags_brax.errors import InputError
from sags_brax.evaluation import evaluate, goal_metrics
from sags_brax.fileio import atomic_write
from sags_brax.planning import plan_settings
from sags_brax.provenance import command_line, provenance
from sags_brax.report import report as write_page
from sags_brax.rundir import RunDir
from sags_brax.runner import train
from sags_brax.viz import figure_name, paper_figures, training_curves

DEFAULT_SKILLS = (2, 8)
RUNS_DIR = os.path.join("runs", "reproduce")
REPRODUCE_ITERATIONS = 250  # the schedule results/REPORT.md was measured with
SWEEP_ALPHAS = (0.0, 0.01, 0.25)


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="train n = 2 and n = 8 for several seeds, make "
                       "every figure and write results/REPORT.md",
                       description=__doc__.split("\n\n", 1)[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", default="3", help="how many seeds (0, 1, ...; default 3), or "
                   "a comma list of seeds such as 0,4,7 (one seed: '7,')")
    p.add_argument("--skills", default=",".join(map(str, DEFAULT_SKILLS)),
                   help="comma list of skill counts (default 2,8)")
    p.add_argument("--iterations", type=int, help="training iterations per run (default: "
                   f"{REPRODUCE_ITERATIONS}, the report's schedule)")
    p.add_argument("--env", default="amoeba", help="environment (default amoeba)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config field for every run (repeatable)")
    p.add_argument("--out", default="results", help="report folder (default results/)")
    p.add_argument("--runs", default=RUNS_DIR,
                   help="folder for the run directories (default runs/reproduce)")
    p.add_argument("--reuse", action="store_true", help="reuse finished runs in --runs "
                   "whose config matches instead of training them again")
    p.add_argument("--formats", default="png,pdf", help="figure formats for the first "
                   "seed (default png,pdf); other seeds' figures are PNG")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no training progress bars")


def parse_seeds(text: str) -> list[int]:
    t = text.replace(" ", "")
    try:
        if "," in t:
            seeds = [int(s) for s in t.split(",") if s]
        else:
            k = int(t)
            if k < 1:
                raise ValueError
            seeds = list(range(k))
    except ValueError:
        raise UsageError(f"malformed --seeds {text!r}: expected a count (3) or a comma "
                         "list of seeds (0,4,7)") from None
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise UsageError(f"malformed --seeds {text!r}: seeds must be distinct and >= 0")
    return seeds


def parse_skills(text: str) -> list[int]:
    try:
        sk = [int(s) for s in text.replace(" ", "").split(",") if s]
    except ValueError:
        sk = []
    if not sk or any(s < 1 for s in sk) or len(set(sk)) != len(sk):
        raise UsageError(f"malformed --skills {text!r}: expected distinct positive counts "
                         "such as 2,8")
    return sk


def run(args) -> int:
    split_cores()  # before JAX starts: each run's encoder updates on the second core
    overrides = dict(parse_override(t) for t in args.set)
    for k in ("skills", "seed", "iterations", "env"):
        if k in overrides:
            raise UsageError(f"--set {k}=... is not allowed here; use --{k}"
                             + ("s" if k in ("skills", "seed") else ""))
    formats = parse_list(args.formats, ALLOWED_FORMATS, "format")
    command = command_line(args)
    argv = [a for a in shlex.split(command)[1:] if a != "--no-compile-cache"][1:]
    reproduce(parse_seeds(args.seeds), parse_skills(args.skills), iterations=args.iterations,
              env=args.env, overrides=overrides, out=args.out, runs_dir=args.runs,
              reuse=args.reuse, figures=not args.no_figures, formats=formats,
              progress=not args.quiet, argv=argv, command=command)
    return 0


# ------------------------------------------------------------------------- measuring
class _Clock:
    def __init__(self):
        self.t0 = time.time()

    def log(self, msg: str) -> None:
        s = time.time() - self.t0
        print(f"[reproduce {int(s // 60):3d}:{int(s % 60):02d}] {msg}", file=sys.stderr,
              flush=True)


def planning_sweep(agent, alphas=SWEEP_ALPHAS, goals: int = 100, steps: int = 400,
                   radius: float | None = None, seed: int = 0) -> dict | None:
    """Closed-loop planning to ``goals`` goals drawn by the env's protocol
    (``spec.sample_goals``: uniform in [-0.9, 0.9]^2 on Amoeba; a fresh start at the
    origin each) at each temperature, arrival within ``radius`` (default the protocol's):
    ``{alpha: {goal_hit, goal_end}}``; None where the env cannot plan."""
    spec = agent.env.spec
    if not spec.can_plan:
        return None
    radius = plan_settings(spec.protocol, radius).radius
    key = jax.random.PRNGKey(10_000 + seed)
    k_goal, k_run = jax.random.split(key)
    g = np.asarray(spec.sample_goals(k_goal, (goals,)))
    out = {}
    for a in alphas:
        recs, reached = batched.plans(agent, g[:, None], steps,
                                      plan_settings(spec.protocol, radius, a), key=k_run)
        res = goal_metrics(recs["pos"], g, reached[:, 0], radius, steps)
        out[f"{a:g}"] = {k: res[k] for k in ("goal_hit", "goal_end")}
    return out


def log_q_trend(metrics: list[dict]) -> dict:
    """Mean log q over the last 10% of iterations and its change from the 10% before."""
    lq = np.asarray([r["log_q"] for r in metrics if "log_q" in r], np.float64)
    if len(lq) < 2:
        return {"final": float(lq[-1]) if len(lq) else float("nan"), "change": float("nan")}
    w = max(1, len(lq) // 10)
    last = lq[-w:].mean()
    prev = lq[-2 * w:-w].mean() if len(lq) >= 2 * w else lq[0]
    return {"final": float(last), "change": float(last - prev), "window": w}


def measure(agent, seed: int) -> dict:
    """Geometry and the planning sweep of one agent (the eval comes from training); for
    an env without a 2-D position in its features the geometry is only a ``note``, and
    the sweep is None where it cannot plan."""
    geo = skill_geometry(agent, key=jax.random.PRNGKey(seed))
    return {"geometry": geo, "sweep": planning_sweep(agent, seed=seed)}


def _finished_run(run_dir: str, config):
    """The agent of a finished run in ``run_dir`` made with ``config``, or None."""
    run = RunDir(run_dir)
    try:
        if run.config().to_dict() != config.to_dict():
            return None
        ev = run.eval()
        if ev.get("iterations") != config.iterations:
            return None
        agent = load(run_dir)
    except (OSError, ValueError):  # RunDirError and ConfigError are ValueErrors
        return None
    agent.metrics, agent.eval = run.metrics(), ev
    return agent


def report_fields(env: str, iterations=None, overrides=None) -> dict:
    """The config fields every run of the report sets: ``overrides``, then the report's
    schedule (its numbers were measured at 250 iterations of 200 Q updates), not the
    shorter defaults measured since, and no stopping when done."""
    fields = {**(overrides or {}), "env": env}
    if iterations is not None:
        fields["iterations"] = iterations
    fields.setdefault("iterations", REPRODUCE_ITERATIONS)
    if "q_updates" not in envs.info(env).train_defaults:  # not an env's measured schedule
        fields.setdefault("q_updates", DEFAULT_Q_UPDATES)
    fields.setdefault("stop_every", 0)
    return fields


def reproduce(seeds, skills=DEFAULT_SKILLS, iterations=None, env="amoeba", overrides=None,
              out="results", runs_dir=RUNS_DIR, reuse=False,
              figures=True, formats=("png", "pdf"), progress=True, argv=None,
              command: str | None = None) -> dict:
    """Run the whole reproduction; returns the results dict written to metrics.json.
    ``argv``: the command's arguments after ``reproduce``; ``command``: its whole command
    line (default ``sags-brax reproduce`` and ``argv``; None for neither: a call from
    Python), kept in ``res["provenance"]`` with the commit, date, cores, devices and
    eval seeds."""
    clock = _Clock()
    if command is None and argv is not None:
        command = shlex.join(["sags-brax", "reproduce", *argv])
    prov = provenance(command)  # the commit and date the runs start from
    fields = report_fields(env, iterations, overrides)
    base = Config.for_env(env, **{k: v for k, v in fields.items() if k != "env"})
    fig_dir = os.path.join(out, "figures")
    res = {"argv": argv, "seeds": list(seeds), "skills": list(skills), "config": base.to_dict(),
           "overrides": fields, "runs": {}, "untrained": {}, "figures": {},
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                       "python": platform.python_version(), "jax": jax.__version__,
                       "devices": [str(d) for d in jax.devices()]},
           "started": time.strftime("%Y-%m-%d %H:%M:%S"), "provenance": prov}
    total = len(seeds) * len(skills)
    done = 0
    clock.log(f"{total} runs: skills {list(skills)} x seeds {list(seeds)}, "
              f"{base.iterations} iterations each, env {env}")
    for n in skills:
        runs = []
        for seed in seeds:
            cfg = base.replace(skills=n, seed=seed)
            run_dir = os.path.join(runs_dir, f"{env}-n{n}-s{seed}")
            agent = _finished_run(run_dir, cfg) if reuse else None
            reused = agent is not None
            t0 = time.time()
            if reused:
                clock.log(f"n={n} seed {seed}: reusing the finished run in {run_dir}")
            else:
                clock.log(f"n={n} seed {seed}: training {cfg.iterations} iterations "
                          f"-> {run_dir}")
                agent = train(cfg, run_dir, force=True, progress=progress)
                RunDir(run_dir).add_provenance({k: v for k, v in prov.items()
                                                if k != "eval_seeds"})
            t_train = time.time() - t0
            done += 1
            if not reused and done == 1 and total > 1:
                clock.log(f"first run took {t_train:.0f} s (training + eval); the "
                          f"{total - 1} others need about {t_train * (total - 1) / 60:.1f} "
                          "min more")
            t1 = time.time()
            m = measure(agent, seed)
            rec = {"seed": seed, "run_dir": run_dir, "reused": reused,
                   "iterations": cfg.iterations,
                   "train_wall_time": agent.eval.get("train_wall_time"),
                   "eval": {k: v for k, v in agent.eval.items() if k != "protocol"},
                   "log_q_trend": log_q_trend(agent.metrics), **m}
            if figures:
                first = seed == seeds[0]
                rec["figures"] = paper_figures(
                    agent, os.path.join(fig_dir, f"seed{seed}"), seed=seed,
                    formats=formats if first else ("png",), note=clock.log)
            rec["measure_s"] = round(time.time() - t1, 1)
            runs.append(rec)
            _run_page(run_dir, clock)
            clock.log(f"n={n} seed {seed}: {_summary(rec)} "
                      f"({rec['measure_s']:.0f} s measuring and drawing)")
        res["runs"][str(n)] = runs
        if figures:
            res["figures"][f"training_curves_n{n}"] = training_curves(
                [r["run_dir"] for r in runs], os.path.join(fig_dir, figure_name(
                    "training_curves", n)), labels=[f"seed {r['seed']}" for r in runs],
                title=f"Training, n = {n}, {len(runs)} seeds", formats=formats)
        # the chance level: an untrained agent of this n, measured the same way
        res["untrained"][str(n)] = measure_untrained(base.replace(skills=n, seed=seeds[0]),
                                                     seeds[0])
        clock.log(f"n={n}: untrained reference measured")
    res["wall_time_s"] = round(time.time() - clock.t0, 1)
    prov["eval_seeds"] = eval_seeds(res)
    res["claims"] = claims(res)
    os.makedirs(out, exist_ok=True)
    atomic_write(os.path.join(out, "metrics.json"),
                 json.dumps(_jsonable(res), indent=1).encode())
    report = write_report(res, out)
    clock.log(f"done in {res['wall_time_s'] / 60:.1f} min: {report}")
    return res


def _run_page(run_dir: str, clock: _Clock) -> None:
    """The run's page (``sags_brax.report``, without figures or video: the report's
    figures are drawn apart), which REPORT.md links; a failure is a line of the log."""
    try:
        write_page(run_dir, figures=False, video=False)
    except InputError as e:
        clock.log(f"no page for {run_dir}: {e}")


def eval_seeds(res: dict) -> dict:
    """``{"n = 2": [the final eval's seed of each run], ..., "untrained n = 2": [...]}``,
    as each eval recorded it (training's: ``config.seed + 1000``)."""
    out = {f"n = {n}": [r["eval"].get("seed") for r in runs]
           for n, runs in res["runs"].items()}
    out.update({f"untrained n = {n}": [u["eval"].get("seed")]
                for n, u in res["untrained"].items()})
    return out


def untrained_agent(cfg):
    """The agent of ``cfg`` as initialised for its seed (what training starts from)."""
    return untrained(cfg)


def measure_untrained(cfg, seed: int) -> dict:
    """The eval (seed ``cfg.seed + 1000``, as training's), geometry and sweep of the
    untrained agent of ``cfg``: the chance level of the report."""
    agent = untrained_agent(cfg)
    ev = evaluate(agent, seed=cfg.seed + 1000, chance=False)
    return {"eval": {k: v for k, v in ev.items() if k != "protocol"}, **measure(agent, seed)}


def _summary(rec: dict) -> str:
    """One log line of a run's main numbers (``n/a`` where the env has none)."""
    e, g = rec["eval"], rec["geometry"]

    def f(v, fmt="{:.2f}"):
        return "n/a" if v is None or not math.isfinite(v) else fmt.format(v)

    comp = g.get("composition", {}).get("monotone_fraction")
    return (f"log_q {f(e['log_q'], '{:.3f}')} coverage {f(e['coverage'])} goal_hit "
            f"{f(e.get('goal_hit'))} goal_end {f(e.get('goal_end'))} waypoints "
            f"{f(e.get('waypoint_done'))} composition {f(comp)}")


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, (np.floating, np.integer)):
        return _jsonable(x.item())
    return x

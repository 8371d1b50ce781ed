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
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time

import numpy as np

DEFAULT_SKILLS = (2, 8)
RUNS_DIR = os.path.join("runs", "reproduce")
ONE = "{:.1f}"
SWEEP_ALPHAS = (0.0, 0.01, 0.25)

# Verdict thresholds: written into the report next to each verdict.
ORTHOGONAL_DEG = (75.0, 60.0)          # mean gradient angle >= supported, >= partly
ALIGN_DEG = (30.0, 45.0)               # skill vs gradient angle <= supported, <= partly
COMPOSE = ((0.9, 15.0), (0.75, 30.0))  # (monotone >=, error <=): supported, partly
COVERAGE = (0.75, 0.5)                 # coverage >= supported, >= partly
PLAN_HIT_END = ((0.9, 0.8), (0.6, 0.4))  # (goal_hit >=, goal_end >=)
WAYPOINTS = (0.8, 0.5)
DUP_DEG = 10.0                         # two skills' lines closer than this: near-duplicate
PLATEAU = 0.01                         # |change of log q| over the last 10% of training


def add_parser(sub) -> None:
    import argparse

    p = sub.add_parser("reproduce", help="train n = 2 and n = 8 for several seeds, make "
                       "every figure and write results/REPORT.md",
                       description=__doc__.split("\n\n", 1)[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", default="3", help="how many seeds (0, 1, ...; default 3), or "
                   "a comma list of seeds such as 0,4,7 (one seed: '7,')")
    p.add_argument("--skills", default=",".join(map(str, DEFAULT_SKILLS)),
                   help="comma list of skill counts (default 2,8)")
    p.add_argument("--iterations", type=int, help="training iterations per run (default: "
                   "the Config default)")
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
    from sags_brax.cli import UsageError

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
    from sags_brax.cli import UsageError

    try:
        sk = [int(s) for s in text.replace(" ", "").split(",") if s]
    except ValueError:
        sk = []
    if not sk or any(s < 1 for s in sk) or len(set(sk)) != len(sk):
        raise UsageError(f"malformed --skills {text!r}: expected distinct positive counts "
                         "such as 2,8")
    return sk


def run(args) -> int:
    from sags_brax.commands.figures import ALLOWED_FORMATS, parse_list
    from sags_brax.config import parse_override

    overrides = dict(parse_override(t) for t in args.set)
    for k in ("skills", "seed", "iterations", "env"):
        if k in overrides:
            from sags_brax.cli import UsageError

            raise UsageError(f"--set {k}=... is not allowed here; use --{k}"
                             + ("s" if k in ("skills", "seed") else ""))
    formats = parse_list(args.formats, ALLOWED_FORMATS, "format")
    argv = sys.argv[2:] if sys.argv[1:2] == ["reproduce"] else sys.argv[1:]
    reproduce(parse_seeds(args.seeds), parse_skills(args.skills), iterations=args.iterations,
              env=args.env, overrides=overrides, out=args.out, runs_dir=args.runs,
              reuse=args.reuse, figures=not args.no_figures, formats=formats,
              progress=not args.quiet, argv=argv)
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
                   radius: float = 0.05, seed: int = 0) -> dict:
    """Closed-loop planning to ``goals`` goals uniform in [-0.9, 0.9]^2 (a fresh start at
    the origin each) at each temperature: ``{alpha: {goal_hit, goal_end}}``."""
    import jax

    from sags_brax import batched

    key = jax.random.PRNGKey(10_000 + seed)
    k_goal, k_run = jax.random.split(key)
    g = np.asarray(jax.random.uniform(k_goal, (goals, 2), minval=-0.9, maxval=0.9))
    out = {}
    for a in alphas:
        obs, reached = batched.plans(agent, g[:, None], steps, a, radius, key=k_run)
        final = np.linalg.norm(obs[:, -1, :2] - g, axis=-1)
        out[f"{a:g}"] = {"goal_hit": float(np.mean(reached[:, 0] >= 0)),
                         "goal_end": float(np.mean(final < radius))}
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
    """Geometry and the planning sweep of one agent (the eval comes from training)."""
    import jax

    from sags_brax.composition import skill_geometry

    geo = skill_geometry(agent, key=jax.random.PRNGKey(seed))
    return {"geometry": geo, "sweep": planning_sweep(agent, seed=seed)}


def _finished_run(run_dir: str, config):
    """The agent of a finished run in ``run_dir`` made with ``config``, or None."""
    from sags_brax.agent import load
    from sags_brax.viz import read_metrics

    try:
        with open(os.path.join(run_dir, "config.json")) as fh:
            if json.load(fh) != config.to_dict():
                return None
        with open(os.path.join(run_dir, "eval.json")) as fh:
            ev = json.load(fh)
        if ev.get("iterations") != config.iterations:
            return None
        agent = load(run_dir)
    except (OSError, ValueError):
        return None
    agent.metrics = read_metrics(run_dir)
    agent.eval = ev
    return agent


def reproduce(seeds, skills=DEFAULT_SKILLS, iterations=None, env="amoeba", overrides=None,
              out="results", runs_dir=RUNS_DIR, reuse=False,
              figures=True, formats=("png", "pdf"), progress=True, argv=None) -> dict:
    """Run the whole reproduction; returns the results dict written to metrics.json."""
    import jax

    import sags_brax
    from sags_brax.agent import Agent
    from sags_brax.checkpoint import atomic_write
    from sags_brax.config import Config
    from sags_brax.evaluation import evaluate
    from sags_brax.train import make_train

    clock = _Clock()
    fields = dict(overrides or {})
    fields["env"] = env
    if iterations is not None:
        fields["iterations"] = iterations
    base = Config().replace(**fields)
    fig_dir = os.path.join(out, "figures")
    res = {"argv": argv, "seeds": list(seeds), "skills": list(skills), "config": base.to_dict(),
           "overrides": fields, "runs": {}, "untrained": {}, "figures": {},
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                       "python": platform.python_version(), "jax": jax.__version__,
                       "devices": [str(d) for d in jax.devices()]},
           "started": time.strftime("%Y-%m-%d %H:%M:%S")}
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
                agent = sags_brax.train(cfg, run_dir, force=True, progress=progress)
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
                from sags_brax.viz import paper_figures

                first = seed == seeds[0]
                rec["figures"] = paper_figures(
                    agent, os.path.join(fig_dir, f"seed{seed}"), seed=seed,
                    formats=formats if first else ("png",))
            rec["measure_s"] = round(time.time() - t1, 1)
            runs.append(rec)
            e, g = rec["eval"], rec["geometry"]
            clock.log(f"n={n} seed {seed}: log_q {e['log_q']:.3f} coverage {e['coverage']:.2f} "
                      f"goal_hit {e['goal_hit']:.2f} goal_end {e['goal_end']:.2f} waypoints "
                      f"{e['waypoint_done']:.2f} composition "
                      f"{g['composition']['monotone_fraction']:.2f} "
                      f"({rec['measure_s']:.0f} s measuring and drawing)")
        res["runs"][str(n)] = runs
        if figures:
            from sags_brax.viz import figure_name, training_curves

            res["figures"][f"training_curves_n{n}"] = training_curves(
                [r["run_dir"] for r in runs], os.path.join(fig_dir, figure_name(
                    "training_curves", n)), labels=[f"seed {r['seed']}" for r in runs],
                title=f"Training, n = {n}, {len(runs)} seeds", formats=formats)
        # the chance level: an untrained agent of this n, measured the same way
        cfg = base.replace(skills=n, seed=seeds[0])
        init, _ = make_train(cfg)
        st = jax.jit(init)(jax.random.PRNGKey(cfg.seed))
        untrained = Agent(cfg, st.q_params, st.enc_params)
        ev = evaluate(untrained, seed=cfg.seed + 1000)
        res["untrained"][str(n)] = {"eval": {k: v for k, v in ev.items() if k != "protocol"},
                                    **measure(untrained, seeds[0])}
        clock.log(f"n={n}: untrained reference measured")
    res["wall_time_s"] = round(time.time() - clock.t0, 1)
    res["claims"] = claims(res)
    os.makedirs(out, exist_ok=True)
    atomic_write(os.path.join(out, "metrics.json"),
                 json.dumps(_jsonable(res), indent=1).encode())
    report = write_report(res, out)
    clock.log(f"done in {res['wall_time_s'] / 60:.1f} min: {report}")
    return res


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


# ------------------------------------------------------------------------- the table
def _row(rec: dict, n: int) -> dict:
    e, g = rec["eval"], rec["geometry"]
    comp = g.get("composition", {})
    row = {"log_q": e["log_q"], "coverage": e["coverage"], "goal_hit": e["goal_hit"],
           "goal_end": e["goal_end"], "goal_steps": e["goal_steps"],
           "waypoint_done": e["waypoint_done"]}
    if "gradient_angle" in g:
        row["grad_angle"] = g["gradient_angle"]["mean_deg"]
    if "gradient_angle_interior" in g:
        row["grad_angle_in"] = g["gradient_angle_interior"]["mean_deg"]
        row["grad_dir_angle"] = g["mean_direction_angle_deg"]
    if "direction_similarity" in g and n > 2:
        ds = g["direction_similarity"]
        row.update(max_cos=ds["max_abs_cos"], min_angle=ds["min_line_angle_deg"],
                   dups=float(len(ds["near_duplicates"])), distinct=float(
                       ds["distinct_directions"]), field_corr=g["field_correlation_max"])
    row["align"] = g["alignment"]["mean_deg"]
    if comp:
        row["comp_mono"] = comp["monotone_fraction"]
        row["comp_err"] = comp["mean_error_deg"]
        total = comp["scored"] + comp["ambiguous"]
        row["comp_scored"] = comp["scored"] / total if total else float("nan")
    return row


COLUMNS = {  # key: (header, format)
    "log_q": ("log q", "{:.3f}"), "coverage": ("coverage", "{:.2f}"),
    "goal_hit": ("goal hit", "{:.2f}"), "goal_end": ("goal end", "{:.2f}"),
    "goal_steps": ("goal steps", "{:.0f}"), "waypoint_done": ("waypoints", "{:.2f}"),
    "grad_angle": ("grad angle (°)", "{:.1f}"),
    "grad_angle_in": ("grad angle, interior (°)", "{:.1f}"),
    "grad_dir_angle": ("mean directions (°)", "{:.1f}"), "max_cos": ("max \\|cos\\|", "{:.3f}"),
    "min_angle": ("min angle (°)", "{:.1f}"), "dups": (f"pairs < {DUP_DEG:g}°", "{:.0f}"),
    "distinct": ("distinct dirs", "{:.0f}"), "field_corr": ("max field \\|corr\\|", "{:.2f}"),
    "align": ("skill vs grad (°)", "{:.1f}"), "comp_mono": ("comp. monotone", "{:.2f}"),
    "comp_err": ("comp. error (°)", "{:.1f}"), "comp_scored": ("comp. scored", "{:.2f}"),
}


def _fmt(key, v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return COLUMNS[key][1].format(v)


def _stats(values):
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], np.float64)
    if not len(v):
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def table(res: dict, n: int) -> str:
    runs = res["runs"][str(n)]
    rows = [_row(r, n) for r in runs]
    keys = [k for k in COLUMNS if any(k in r for r in rows)]
    head = ["seed", "train (s)"] + [COLUMNS[k][0] for k in keys]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r, row in zip(runs, rows, strict=True):
        t = r.get("train_wall_time")
        lines.append("| " + " | ".join([str(r["seed"]), "n/a" if t is None else f"{t:.0f}"]
                                       + [_fmt(k, row.get(k)) for k in keys]) + " |")
    cells = []
    for k in keys:
        m, s = _stats([row.get(k) for row in rows])
        cells.append("n/a" if not math.isfinite(m) else f"{_fmt(k, m)} ± {_fmt(k, s)}")
    t_m, t_s = _stats([r.get("train_wall_time") for r in runs])
    lines.append("| **mean ± std** | " + (f"{t_m:.0f} ± {t_s:.0f}" if math.isfinite(t_m)
                                          else "n/a") + " | " + " | ".join(cells) + " |")
    u = res["untrained"].get(str(n))
    if u:
        urow = _row({**u, "seed": "-"}, n)
        lines.append("| untrained | - | " + " | ".join(_fmt(k, urow.get(k)) for k in keys)
                     + " |")
    return "\n".join(lines)


# ------------------------------------------------------------------------ the claims
def _vals(res, n, fn):
    out = []
    for r in res["runs"].get(str(n), []):
        try:
            v = fn(r)
        except (KeyError, TypeError, IndexError):
            continue
        if v is not None and math.isfinite(v):
            out.append(float(v))
    return out


def _ms(vals, fmt="{:.2f}") -> str:
    if not vals:
        return "n/a"
    m, s = _stats(vals)
    per = ", ".join(fmt.format(v) for v in vals)
    return f"{fmt.format(m)} ± {fmt.format(s)} (seeds: {per})"


def _untrained(res, n, fn, fmt="{:.2f}") -> str:
    u = res["untrained"].get(str(n))
    try:
        v = fn(u) if u else None
    except (KeyError, TypeError, IndexError):
        v = None
    return "n/a" if v is None or not math.isfinite(v) else fmt.format(v)


def _pair01(r):
    cs = [c for c in r["geometry"]["composition"]["cases"]
          if c["i"] == 0 and c["j"] == 1 and not c["ambiguous"]]
    if not cs:
        return float("nan"), float("nan")
    return (float(np.mean([c["monotone_fraction"] for c in cs])),
            float(np.mean([c["mean_error_deg"] for c in cs])))


def _grade(ok: bool, partly: bool) -> str:
    return "supported" if ok else ("partly supported" if partly else "NOT supported")


def claims(res: dict) -> list[dict]:
    """The paper's claims about its figures, each with the measurement and a verdict."""
    out = []
    has2, has8 = "2" in res["runs"], "8" in res["runs"]

    def add(fig, claim, measured, verdict, rule):
        out.append({"figure": fig, "claim": claim, "measured": measured, "verdict": verdict,
                    "rule": rule})

    for n in sorted(int(k) for k in res["runs"]):
        tr = _vals(res, n, lambda r: r["log_q_trend"]["change"])
        fin = _vals(res, n, lambda r: r["log_q_trend"]["final"])
        ok = bool(tr) and all(abs(v) < PLATEAU for v in tr)
        add(f"training, n = {n}", "trained until the average log q converged",
            f"log q over the last 10% of iterations {_ms(fin, '{:.3f}')}; change from the "
            f"10% before {_ms(tr, '{:+.4f}')}",
            "converged" if ok else "NOT converged (log q still moving)",
            f"converged if |change| < {PLATEAU} in every seed")
    if has2:
        ang = _vals(res, 2, lambda r: r["geometry"]["gradient_angle"]["mean_deg"])
        ang_in = _vals(res, 2, lambda r: r["geometry"].get(
            "gradient_angle_interior", {}).get("mean_deg", float("nan")))
        ang_dir = _vals(res, 2, lambda r: r["geometry"].get("mean_direction_angle_deg",
                                                           float("nan")))
        m = np.mean(ang) if ang else float("nan")
        add("Fig. 1", "n = 2: the gradients of the two skills are orthogonal",
            f"mean angle between the lines of grad L0 and grad L1 over a 21 x 21 grid "
            f"{_ms(ang, '{:.1f}')}°; untrained "
            f"{_untrained(res, 2, lambda u: u['geometry']['gradient_angle']['mean_deg'], ONE)}°"
            f"; in the interior (|x|, |y| <= 0.7) {_ms(ang_in, '{:.1f}')}°; between the "
            f"two skills' mean gradient directions {_ms(ang_dir, '{:.1f}')}°",
            _grade(m >= ORTHOGONAL_DEG[0], m >= ORTHOGONAL_DEG[1]),
            f"supported if the mean >= {ORTHOGONAL_DEG[0]:g}°, partly if >= "
            f"{ORTHOGONAL_DEG[1]:g}° (90° = orthogonal)")
    for n, fig in ((2, "Fig. 2"), (8, "Figs. 2, 8 (n = 8)")):
        if str(n) not in res["runs"]:
            continue
        al = _vals(res, n, lambda r: r["geometry"]["alignment"]["mean_deg"])
        m = np.mean(al) if al else float("nan")
        add(fig, f"n = {n}: skills line up with the gradients of the latent field",
            f"angle between the displacement of w = ±e_i (50 greedy steps) and ± the mean "
            f"gradient direction of L_i: {_ms(al, '{:.1f}')}°; untrained "
            f"{_untrained(res, n, lambda u: u['geometry']['alignment']['mean_deg'], '{:.1f}')}°"
            " (90° = chance)",
            _grade(m <= ALIGN_DEG[0], m <= ALIGN_DEG[1]),
            f"supported if <= {ALIGN_DEG[0]:g}°, partly if <= {ALIGN_DEG[1]:g}°")
    for n, fig, what in ((2, "Fig. 3", "all sign choices of the two skills"),
                         (8, "Fig. 5", "all pairs and sign choices")):
        if str(n) not in res["runs"]:
            continue
        mono = _vals(res, n, lambda r: r["geometry"]["composition"]["monotone_fraction"])
        err = _vals(res, n, lambda r: r["geometry"]["composition"]["mean_error_deg"])
        mm = np.mean(mono) if mono else float("nan")
        me = np.mean(err) if err else float("nan")
        um = _untrained(res, n, lambda u: u["geometry"]["composition"]["monotone_fraction"])
        ue = _untrained(res, n, lambda u: u["geometry"]["composition"]["mean_error_deg"],
                        "{:.1f}")
        sc = _vals(res, n, lambda r: r["geometry"]["composition"]["scored"] / max(
            1, r["geometry"]["composition"]["scored"] + r["geometry"]["composition"][
                "ambiguous"]))
        text = (f"interpolating attention (11 steps, greedy, 50 steps, {what}): fraction "
                f"of steps whose heading turns monotonically {_ms(mono)}, mean error "
                f"against the linear arc {_ms(err, '{:.1f}')}°; untrained {um}, {ue}° "
                f"(scored: interpolations whose endpoint headings are 20° to 170° apart, "
                f"{_ms(sc)} of them)")
        if n > 2:
            p = [v for v in (_pair01(r) for r in res["runs"][str(n)])
                 if math.isfinite(v[0])]
            if p:
                text += (f"; first two skills only (the paper's Fig. 5): monotone "
                         f"{_ms([a for a, _ in p])}, error {_ms([b for _, b in p], '{:.1f}')}°")
        add(fig, f"n = {n}: skills combine in a semantically meaningful way, direction "
            "being interpolated as attention is", text,
            _grade(mm >= COMPOSE[0][0] and me <= COMPOSE[0][1],
                   mm >= COMPOSE[1][0] and me <= COMPOSE[1][1]),
            f"supported if monotone >= {COMPOSE[0][0]:g} and error <= {COMPOSE[0][1]:g}°, "
            f"partly if >= {COMPOSE[1][0]:g} and <= {COMPOSE[1][1]:g}°")
    if has8:
        cov = _vals(res, 8, lambda r: r["eval"]["coverage"])
        m = np.mean(cov) if cov else float("nan")
        add("Fig. 4", "n = 8: 64 random skills visit almost every part of the state space",
            f"coverage of the 20 x 20 cells {_ms(cov)}; untrained "
            f"{_untrained(res, 8, lambda u: u['eval']['coverage'])}",
            _grade(m >= COVERAGE[0], m >= COVERAGE[1]),
            f"supported if >= {COVERAGE[0]:g}, partly if >= {COVERAGE[1]:g}")
        dups = _vals(res, 8, lambda r: len(r["geometry"]["direction_similarity"][
            "near_duplicates"]))
        mins = _vals(res, 8, lambda r: r["geometry"]["direction_similarity"][
            "min_line_angle_deg"])
        dist = _vals(res, 8, lambda r: r["geometry"]["direction_similarity"][
            "distinct_directions"])
        fc = _vals(res, 8, lambda r: r["geometry"]["field_correlation_max"])
        k = len(dups)
        some = k > 0 and sum(d >= 1 for d in dups) * 2 > k
        ud = _untrained(res, 8, lambda u: len(u["geometry"]["direction_similarity"][
            "near_duplicates"]), "{:.0f}")
        add("Fig. 8", "n = 8: some of the skills converged to being nearly identical",
            f"pairs of skills whose mean gradient lines are within {DUP_DEG:g}°: "
            f"{_ms(dups, '{:.0f}')}; smallest angle between two skills {_ms(mins, '{:.1f}')}° "
            f"(8 lines in the plane always have a pair within 180/8 = 22.5°); max |corr| "
            f"of two latent fields {_ms(fc)}; untrained: {ud} pairs",
            "supported" if some else "NOT supported",
            f"supported if a pair within {DUP_DEG:g}° exists in most seeds"
            + (". The untrained encoder has such pairs too, so they need not be learned"
               if ud not in ("n/a", "0") else ""))
        mostly = k > 0 and sum(d >= 4 for d in dist) * 2 > k
        add("Fig. 8", "n = 8: the gradients of the skills point in mostly different "
            "directions", f"distinct directions (lines > {DUP_DEG:g}° apart) among the 8 "
            f"skills: {_ms(dist, '{:.0f}')}; untrained "
            + _untrained(res, 8, lambda u: u["geometry"]["direction_similarity"][
                "distinct_directions"], "{:.0f}"),
            "supported" if mostly else "NOT supported",
            "supported if at least 4 of 8 distinct directions in most seeds")
        hit = _vals(res, 8, lambda r: r["eval"]["goal_hit"])
        end = _vals(res, 8, lambda r: r["eval"]["goal_end"])
        mh = np.mean(hit) if hit else float("nan")
        me = np.mean(end) if end else float("nan")
        add("Fig. 6", "n = 8: in-the-loop planning moves to the target and stops there",
            f"50 random goals, 400 steps, alpha 0.01: reached {_ms(hit)}, there at the end "
            f"{_ms(end)}; steps to arrive "
            f"{_ms(_vals(res, 8, lambda r: r['eval']['goal_steps']), '{:.0f}')} "
            "(a straight line needs about 31)",
            _grade(mh >= PLAN_HIT_END[0][0] and me >= PLAN_HIT_END[0][1],
                   mh >= PLAN_HIT_END[1][0] and me >= PLAN_HIT_END[1][1]),
            f"supported if hit >= {PLAN_HIT_END[0][0]:g} and end >= {PLAN_HIT_END[0][1]:g}, "
            f"partly if >= {PLAN_HIT_END[1][0]:g} and >= {PLAN_HIT_END[1][1]:g}")
        sw = {a: (_vals(res, 8, lambda r, a=a: r["sweep"][a]["goal_hit"]),
                  _vals(res, 8, lambda r, a=a: r["sweep"][a]["goal_end"]))
              for a in ("0", "0.01", "0.25")}
        means = {a: (np.mean(h) if h else float("nan"), np.mean(e) if e else float("nan"))
                 for a, (h, e) in sw.items()}
        best = means["0.01"][0] >= max(means["0"][0], means["0.25"][0]) - 0.02
        poor = means["0.25"][0] <= means["0.01"][0] - 0.05
        add("Fig. 6", "alpha = 0.01 plans best; the training alpha = 0.25 does poorly; "
            "greedy does better than 0.25 but can get stuck",
            "100 random goals (not the eval's), 400 steps: " + "; ".join(
                f"alpha {a}: hit {_ms(h)}, end {_ms(e)}" for a, (h, e) in sw.items()),
            _grade(best and poor, best or poor),
            "supported if 0.01 is within 0.02 of the best hit rate and 0.25 is at least 0.05 "
            "below it; partly if one holds")
        wp = _vals(res, 8, lambda r: r["eval"]["waypoint_done"])
        m = np.mean(wp) if wp else float("nan")
        add("Fig. 7", "n = 8: the agent follows a path of waypoints: skills are not bound "
            "to the start state", f"tours of 4 random waypoints completed in 800 steps: "
            f"{_ms(wp)}", _grade(m >= WAYPOINTS[0], m >= WAYPOINTS[1]),
            f"supported if >= {WAYPOINTS[0]:g}, partly if >= {WAYPOINTS[1]:g}")
    return out


# ------------------------------------------------------------------------ the report
PAPER_FIGURES = (  # (paper figure, n, kind, caption)
    ("Fig. 1", 2, "latent_field", "Latent space encodings projected onto the (x, y) plane, "
     "n = 2, with gradient arrows."),
    ("Fig. 2", 2, "skill_paths", "Paths with different skill inputs, n = 2; legend A ⊙ C."),
    ("Fig. 3", 2, "interpolation", "Interpolating attention between the two skills, n = 2, "
     "greedy."),
    ("Fig. 4", 8, "random_skills", "64 random skill conditions and attentions, n = 8."),
    ("Fig. 5", 8, "interpolation", "Interpolating attention between the first two skills, "
     "n = 8, greedy."),
    ("Fig. 6", 8, "planning", "In-the-loop planning from the start to each target, n = 8, "
     "alpha 0.01."),
    ("Fig. 7", 8, "waypoints", "Following a path of waypoints, n = 8, alpha 0.01."),
    ("Fig. 8", 8, "latent_field", "Latent space encodings projected onto the (x, y) plane, "
     "n = 8."),
)


def _cell(text: str) -> str:
    """Text for a markdown table cell: pipes escaped."""
    return str(text).replace("|", "\\|")


def _rel(path: str, out: str) -> str:
    return os.path.relpath(path, out).replace(os.sep, "/")


def write_report(res: dict, out: str) -> str:
    from sags_brax.checkpoint import atomic_write

    cfg = res["config"]
    seeds = res["seeds"]
    extra = [f"{k}={v!r}" for k, v in res["overrides"].items() if k not in ("env", "iterations")]
    L = ["# SAGS reproduction report", "",
         f"Generated by `sags-brax reproduce {' '.join(res.get('argv') or [])}`".rstrip()
         + f" on {res['started']}; total wall time {res['wall_time_s'] / 60:.1f} min on "
         f"{res['machine']['platform']} ({res['machine']['cpus']} CPUs, jax "
         f"{res['machine']['jax']}).", "",
         f"Env `{cfg['env']}`, skills {res['skills']}, seeds {seeds}, "
         f"{cfg['iterations']} iterations of {cfg['num_envs']} episodes x "
         f"{cfg['episode_length']} steps "
         f"({cfg['iterations'] * cfg['num_envs'] * cfg['episode_length']:,} env steps) per run. "
         "Every other setting is the `sags_brax.Config` default"
         + (f", except {', '.join(extra)}" if extra else "") + ".",
         "",
         "## Metrics", "",
         "Evaluation protocol (`sags_brax.evaluation`): log q of random skills at the "
         "training temperature; coverage = fraction of the 20 x 20 cells of [-1, 1]^2 "
         "visited by 64 random skills (200 steps, alpha 0.01); goal hit / end = fraction of "
         "50 random goals reached at any step / at step 400 by the closed-loop planner "
         "(alpha 0.01, radius 0.05); goal steps = mean steps to arrive (a miss counts 400); "
         "waypoints = fraction of 10 tours of 4 random waypoints completed. Skill geometry "
         "(`sags_brax.composition`, 21 x 21 grid of [-1, 1]^2, heading 0): grad angle = "
         "mean angle between the lines of the two latent gradients (n = 2, 90° = "
         "orthogonal); max |cos|, min angle, near-duplicate pairs and distinct directions "
         "of the skills' mean gradient directions (n > 2); max field |corr| = the largest "
         "|correlation| between two latent fields; skill vs grad = angle between the "
         "displacement of w = ±e_i and ± the mean gradient of L_i (90° = chance); "
         "composition = interpolating w from C_i e_i to C_j e_j in 11 steps (greedy, 50 "
         "steps from the origin, all pairs and sign choices): fraction of steps whose "
         "heading turns monotonically along the shorter arc, and the mean error against "
         "the linearly interpolated heading, over the interpolations whose endpoint "
         "headings are 20° to 170° apart (comp. scored = their fraction; an agent that "
         "ignores its skill has none). Mean ± sample std over seeds; the untrained "
         "row is a freshly initialised agent, the chance level.", ""]
    for n in res["skills"]:
        L += [f"### n = {n}", "", table(res, n), ""]
    L += ["## The paper's claims, measured", "",
          "| figure | claim | measured | verdict |", "|---|---|---|---|"]
    for c in res["claims"]:
        L.append(f"| {c['figure']} | {_cell(c['claim'])} | {_cell(c['measured'])} | "
                 f"**{c['verdict']}** ({_cell(c['rule'])}) |")
    L.append("")
    bad = [c for c in res["claims"] if "NOT" in c["verdict"]]
    if bad:
        L += ["Claims the numbers do not support:", ""] + [
            f"- {c['figure']}: {c['claim']}." for c in bad] + [""]
    if res["figures"] or any(r.get("figures") for rs in res["runs"].values() for r in rs):
        s0 = seeds[0]
        L += ["## Figures", "", f"Seed {s0}'s agents, in the paper's order. Every seed's "
              "figures (including the kinds the paper drew only for the other n) are in "
              + ", ".join(f"[`figures/seed{s}/`](figures/seed{s}/)" for s in seeds) + ".",
              ""]
        for fig, n, kind, cap in PAPER_FIGURES:
            runs = res["runs"].get(str(n))
            if not runs or not runs[0].get("figures") or kind not in runs[0]["figures"]:
                continue
            png = runs[0]["figures"][kind][0]
            L += [f"**{fig}.** {cap}", "", f"![{fig}]({_rel(png, out)})", ""]
        for n in res["skills"]:
            key = f"training_curves_n{n}"
            if key in res["figures"]:
                L += [f"**Training, n = {n}.** log q, reward, entropy and losses against env "
                      "steps, one line per seed.", "",
                      f"![training n = {n}]({_rel(res['figures'][key][0], out)})", ""]
    path = os.path.join(out, "REPORT.md")
    atomic_write(path, "\n".join(L).encode())
    return path

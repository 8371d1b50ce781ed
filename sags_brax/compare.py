"""SAGS against DIAYN and METRA in one harness (``sags-brax compare``).

``compare(env, out)`` trains every method of ``methods`` on ``env`` with the same config
but for the method (``Config.for_env(env, method=m, **changes)``: the same env-step budget,
agent, networks and seeds), each method's seeds as one program (``sags_brax.sweep``), then
evaluates every run with the same protocol (``sags_brax.evaluation``, eval seed
``eval_seed``) and writes:

    <out>/<env>/<method>/<member>/  normal run directories
    <report dir>/compare.json       every env compared so far, keyed by env (a later
                                    command's methods join an env's, same budget)
    <report>                        COMPARE.md: a table per env, mean and spread over seeds
    <report dir>/figures/compare_<env>.png   random-skill paths, one panel per method

What each method's goal row means differs and the table says so: SAGS and METRA plan
zero-shot by their own rule; DIAYN has no planner, so its row is best-of-K (each skill
rolled out, the one ending nearest the goal kept). Coverage and the chance rows (uniformly
random actions; each method's untrained agent) are measured the same way for all.

Every results file records how it was made (``provenance``, shared with ``sags-brax
reproduce``): the command line, the source tree's commit, the date, the core count, the
JAX devices and the eval seeds. ``compare.json`` keeps it per method (``methods[m]
["provenance"]``, as one command may have run only some of an env's methods) and, per env,
the distinct ones with the methods each made (``provenance``).
"""

from __future__ import annotations

import datetime
import json
import math
import os
import platform
import re
import shlex
import subprocess
import sys
import time

import jax

from sags_brax import viz
from sags_brax.agent import load
from sags_brax.config import Config
from sags_brax.errors import InputError
from sags_brax.evaluation import evaluate
from sags_brax.fileio import atomic_write
from sags_brax.methods import METHODS
from sags_brax.sweep import members, sweep

ROW_KEYS = ("coverage", "coverage_cells", "goal_hit", "goal_end", "goal_dist", "goal_steps",
            "waypoint_done", "log_q")
NAMES = {"sags": "SAGS", "diayn": "DIAYN", "metra": "METRA"}
PROGRAM = "sags-brax"
_SHA = re.compile(r"[0-9a-f]{40}([0-9a-f]{24})?")  # SHA-1, or SHA-256


# ------------------------------------------------------------------- provenance
def source_commit(path: str | None = None) -> str:
    """The git commit of the source tree at ``path`` (default: this package's folder):
    ``git rev-parse HEAD``, plus ``-dirty`` where ``git status`` shows changes to tracked
    files; ``"unknown"`` where git or the repository is missing, or the folder's
    ``__init__.py`` is not tracked by it (a copy installed into an ignored virtualenv
    inside some repository is not that repository's source). Never raises."""
    here = path or os.path.dirname(os.path.abspath(__file__))

    def git(*args: str) -> str:
        r = subprocess.run(["git", *args], cwd=here, capture_output=True, text=True,
                           timeout=30, check=False)
        if r.returncode:
            raise OSError(r.stderr.strip())
        return r.stdout

    try:
        git("ls-files", "--error-unmatch", "__init__.py")
        sha = git("rev-parse", "HEAD").strip()
        dirty = git("status", "--porcelain", "--untracked-files=no").strip()
    except (OSError, subprocess.SubprocessError, UnicodeDecodeError):
        return "unknown"
    if not _SHA.fullmatch(sha):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


def command_line(args, argv: list[str] | None = None) -> str:
    """The command line of the ``sags-brax`` command parsed into ``args``, as a shell
    takes it: ``argv`` (default ``sys.argv``) with the program named ``sags-brax`` where
    this process is that command (``sags-brax`` or ``python -m sags_brax.cli`` running
    ``args.command``); else (``cli.main`` called with a list, as the tests do) the
    equivalent command rebuilt from ``args``, every option spelled out."""
    argv = list(sys.argv if argv is None else argv)
    words = [a for a in argv[1:] if a != "--no-compile-cache"]
    if (argv and os.path.basename(argv[0]) in (PROGRAM, "cli.py")
            and words[:1] == [args.command]):
        return shlex.join([PROGRAM, *argv[1:]])
    words = [PROGRAM, args.command]
    for key, value in vars(args).items():
        if key in ("command", "no_compile_cache") or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            words.append(flag)
        elif isinstance(value, (list, tuple)):
            for v in value:
                words += [flag, str(v)]
        else:
            words += [flag, str(value)]
    return shlex.join(words)


def _devices() -> list[str]:
    try:
        return [str(d) for d in jax.devices()]
    except RuntimeError:  # no backend could start: the record still gets written
        return ["unknown"]


def provenance(command: str | None, eval_seeds: dict | None = None) -> dict:
    """How a results file was made: ``command`` (its command line; None for a call from
    Python), ``argv`` (this process's ``sys.argv``), ``commit`` (``source_commit``),
    ``date`` (now, UTC, ISO 8601), ``cores`` (``os.cpu_count()``), ``devices`` (JAX's),
    the platform, Python and JAX versions, and ``eval_seeds``: ``{label: [the final
    eval's seed of each run]}`` (the caller fills it in as runs are evaluated)."""
    return {"command": command, "argv": list(sys.argv), "commit": source_commit(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec="seconds"),
            "cores": os.cpu_count(), "devices": _devices(), "platform": platform.platform(),
            "python": platform.python_version(), "jax": jax.__version__,
            "eval_seeds": {k: list(v) for k, v in (eval_seeds or {}).items()}}


def _seeds_text(eval_seeds: dict, names=None) -> str:
    """``eval seeds 1000, 1001 (n = 2, n = 8); 1000 (untrained)``: each label's distinct
    seeds in order, labels with the same seeds together."""
    groups: dict[tuple, list[str]] = {}
    for label, seeds in (eval_seeds or {}).items():
        distinct = tuple(dict.fromkeys("?" if s is None else str(s) for s in seeds))
        groups.setdefault(distinct, []).append((names or {}).get(label, label))
    if not groups:
        return "eval seeds not recorded"
    parts = [f"{', '.join(s) or 'none'} ({', '.join(who)})" for s, who in groups.items()]
    many = len(groups) > 1 or any(len(s) > 1 for s in groups)
    return f"eval seed{'s' if many else ''} " + "; ".join(parts)


def provenance_line(prov: dict | None, names=None) -> str:
    """One Markdown line of ``prov``: "Made by `<command>` at commit `<sha>` on <date>,
    <n> cores (<devices>); eval seeds ..." (``names``: display names of the eval seeds'
    labels)."""
    if not prov:
        return "Made by: not recorded (no command line, commit or date was kept)."
    cmd = f"`{prov['command']}`" if prov.get("command") else "a call from Python"
    devices = ", ".join(prov.get("devices") or []) or "unknown"
    return (f"Made by {cmd} at commit `{prov.get('commit', 'unknown')}` on "
            f"{prov.get('date', 'an unknown date')}, {prov.get('cores', '?')} cores (JAX "
            f"devices: {devices}); {_seeds_text(prov.get('eval_seeds'), names)}.")



def configs(env: str, methods=METHODS, **changes):
    """``{method: Config}`` for ``env`` that differ only in the method (and the fields its
    defaults resolve); refuses methods outside ``METHODS`` and budgets that differ."""
    methods = tuple(methods)
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods or len(set(methods)) != len(methods):
        raise InputError(f"methods {list(methods)!r}: each must be one of "
                         f"{', '.join(METHODS)}, given once")
    if "method" in changes:
        raise InputError("the method is what compare varies; do not set it")
    changes.setdefault("stop_every", 0)  # the same budget: no method stops when done
    cfgs = {m: Config.for_env(env, method=m, **changes) for m in methods}
    budgets = {env_steps(c) for c in cfgs.values()}
    assert len(budgets) == 1, budgets  # only method-dependent fields may differ
    return cfgs


def env_steps(config) -> int:
    return config.iterations * config.num_envs * config.episode_length


def compare(env: str, out: str = "runs/compare", *, methods=METHODS, seeds: int = 3,
            report: str | None = "results/COMPARE.md", eval_seed: int = 0,
            force: bool = False, progress: bool = True, note: str | None = None,
            command: str | None = None, **changes) -> dict:
    """Train and evaluate every method on ``env`` (module doc); returns this env's result
    (what ``compare.json`` holds under ``env``). ``changes``: config fields for every
    method (e.g. ``iterations=10``); ``note``: a line on how these methods were run (e.g.
    what else shared the machine), printed with their rows; ``command``: the command line
    that called this, for the provenance every method's record keeps (``provenance``)."""
    cfgs = configs(env, methods, **changes)
    for cfg in cfgs.values():
        members(cfg, seeds)  # every check before anything is written
    if report is not None:
        _check_report(report)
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
            if chance is None:
                chance = {"random_policy": ev.pop("random_policy"),
                          "untrained": ev.pop("untrained")}
            runs.append({"member": names[k], **{key: ev.get(key) for key in ROW_KEYS},
                         "goal_rule": ev.get("goal_rule"), "eval_seed": ev.get("seed"),
                         "run_dir": os.path.join(out, env, m, names[k])})
        # the eval seed each run was evaluated at (the chance rows: the first run's)
        prov["eval_seeds"][m] = [r.get("eval_seed") for r in runs if "error" not in r]
        result["methods"][m] = {
            "runs": runs, "summary": summarise(runs), "train_wall_s": round(wall, 1),
            "note": note, "provenance": prov,
            "eval_wall_s": round(time.perf_counter() - t1, 1), "chance": chance,
            "config": cfg.to_dict()}
        if report is not None:  # after each method: a long comparison keeps what is done
            write_report(result, report, draw=m == list(cfgs)[-1])
    return result


def summarise(runs: list[dict]) -> dict:
    """Mean and spread (population std) over seeds of each of ``ROW_KEYS``, and how many
    runs they rest on."""
    ok = [r for r in runs if "error" not in r]
    out = {"runs": len(ok), "diverged": len(runs) - len(ok)}
    for k in ROW_KEYS:
        vals = [r[k] for r in ok if r.get(k) is not None]
        if vals:
            mean = sum(vals) / len(vals)
            out[k] = mean
            out[k + "_std"] = math.sqrt(sum((v - mean) ** 2 for v in vals) / len(vals))
    return out


def _say(progress: bool, text: str) -> None:
    if progress:
        print(text, file=sys.stderr, flush=True)


def _check_report(report: str) -> None:
    if not report.endswith(".md"):
        raise InputError(f"--report {report!r} must name a Markdown file (.md)")
    folder = os.path.dirname(os.path.abspath(report))
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise InputError(f"--report {report!r}: {folder!r} is not a folder")


def write_report(result: dict, report: str, draw: bool = True) -> None:
    """Merge ``result`` into ``compare.json`` next to ``report`` (its methods join those
    already there for the env when the seeds, budget and eval seed agree, so methods may
    be compared one command at a time; else it replaces them), draw the env's figure from
    the first run of each method (with ``draw``), and write ``report`` for every env
    compared so far."""
    folder = os.path.dirname(os.path.abspath(report))
    os.makedirs(os.path.join(folder, "figures"), exist_ok=True)
    store = os.path.join(folder, "compare.json")
    everything = {}
    if os.path.isfile(store):
        with open(store) as fh:
            everything = json.load(fh)
    env = result["env"]
    old = everything.get(env)
    same = ("seeds", "env_steps", "eval_seed")
    if old and all(old.get(k) == result[k] for k in same):
        result = {**old, **result, "methods": {**old["methods"], **result["methods"]}}
    agents = {}
    for m, res in result["methods"].items() if draw else ():
        run = next((r for r in res["runs"] if "error" not in r and r.get("run_dir")), None)
        if run is not None and os.path.isdir(run["run_dir"]):
            agents[m] = load(run["run_dir"])
    if agents:
        fig = os.path.join(folder, "figures", f"compare_{env}.png")
        figure(agents, fig)
        result["figure"] = os.path.relpath(fig, folder)
    result["provenance"] = env_provenance(result)
    everything[env] = result
    atomic_write(store, json.dumps(everything, indent=1).encode())
    atomic_write(report, markdown(everything).encode())


def env_provenance(result: dict) -> list[dict]:
    """The distinct provenances of an env's methods (one per command that made some of
    them), each with ``methods``: the methods it made, its eval seeds only theirs. A
    method whose record kept none (an older ``compare.json``) is in none."""
    out: list[dict] = []
    for m, res in result["methods"].items():
        prov = res.get("provenance")
        if not prov:
            continue
        key = {k: v for k, v in prov.items() if k != "eval_seeds"}
        for p in out:
            if {k: v for k, v in p.items() if k not in ("eval_seeds", "methods")} == key:
                break
        else:
            p = {**key, "eval_seeds": {}, "methods": []}
            out.append(p)
        p["methods"].append(m)
        p["eval_seeds"][m] = (prov.get("eval_seeds") or {}).get(m, [])
    return out


def figure(agents: dict, path: str, seed: int = 0) -> None:
    """The methods' random-skill paths side by side (Fig. 4 for each, from its own prior)."""
    from matplotlib.figure import Figure  # matplotlib: heavy, loaded to draw

    shown = {m: a for m, a in agents.items() if a is not None}
    fig = Figure(figsize=(4.6 * len(shown), 4.6), layout="constrained")
    for ax, (m, agent) in zip(fig.subplots(1, len(shown), squeeze=False)[0], shown.items(),
                              strict=True):
        viz.draw_random_skills(ax, agent, seed=seed, title=f"{NAMES.get(m, m)}, "
                               f"{agent.spec.protocol.coverage_skills} random skills")
    viz.save(fig, path, formats=("png",))


def _cell(s: dict, k: str, fmt: str = "{:.2f}") -> str:
    if k not in s:
        return "-"
    if s.get("runs", 0) < 2:  # one seed: no spread to show
        return fmt.format(s[k])
    return f"{fmt.format(s[k])} ± {fmt.format(s[k + '_std'])}"


def _chance_cell(row: dict | None, k: str, fmt: str = "{:.2f}") -> str:
    v = None if row is None else row.get(k)
    return "-" if v is None else fmt.format(v)


def markdown(everything: dict) -> str:
    """COMPARE.md for every env in ``everything`` (``compare.json``'s content)."""
    order = ["amoeba", "planar"] + sorted(k for k in everything if k not in ("amoeba", "planar"))
    shown = [e for e in order if e in everything]
    lines = ["# SAGS, DIAYN and METRA in one harness", ""]
    for env in shown:  # how each env's rows were made: one line per command
        provs = env_provenance(everything[env])
        made = {m for p in provs for m in p["methods"]}
        rest = [m for m in everything[env]["methods"] if m not in made]
        whose = [(p, p["methods"]) for p in provs] + ([(None, rest)] if rest else [])
        for p, ms in whose:
            who = "" if len(whose) == 1 else f" ({', '.join(NAMES.get(m, m) for m in ms)})"
            lines.append(f"- **{env}**{who}: {provenance_line(p, NAMES)}")
    lines += ["",
              "Written by `sags-brax compare` (sags_brax/compare.py). Per env: the same "
              "config but for the method, the same env-step budget and seeds, the same "
              "eval protocol (`sags-brax eval`'s keys, docs in sags_brax/evaluation.py). "
              "Cells are mean ± std over seeds. Goal rule: *planner* = the method's "
              "zero-shot rule (SAGS's Algorithm 2, METRA's z = Δφ / ‖Δφ‖), closed loop; "
              "*best of K* = DIAYN, which has no planner: each of its K skills is rolled "
              "out once and the one ending nearest the goal kept (it sees the outcome "
              "before choosing; no waypoint tours). Train wall time is for all seeds of a "
              "method together (one vmapped program, compilation included) on the machine "
              "that ran it. log q: SAGS's eq. 13 on the trajectory, DIAYN's log q(z | s_T) "
              "- log p(z); METRA has none.", ""]
    for env in shown:
        r = everything[env]
        cov = "{:.2f}" if r.get("bounded", True) else "{:.0f}"  # a fraction, or a count
        seeds = f"{r['seeds']} seed{'s' if r['seeds'] > 1 else ''}"
        lines += [f"## {env}", "",
                  f"{seeds} per method, {r['env_steps']:,} env steps per seed, "
                  f"eval seed {r['eval_seed']}.", "",
                  "| method | coverage | cells | goal hit | goal end | goal steps | "
                  "final dist | goal rule | waypoints | log q | train wall s |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        chance_rows = []
        for m in sorted(r["methods"], key=lambda m: (METHODS + (m,)).index(m)):
            res = r["methods"][m]
            s = res["summary"]
            rule = next((x.get("goal_rule") for x in res["runs"] if x.get("goal_rule")), None)
            name = NAMES.get(m, m) + (f" ({s['diverged']} diverged)" if s["diverged"] else "")
            lines.append("| " + " | ".join([
                name, _cell(s, "coverage", cov), _cell(s, "coverage_cells", "{:.1f}"),
                _cell(s, "goal_hit"), _cell(s, "goal_end"), _cell(s, "goal_steps", "{:.1f}"),
                _cell(s, "goal_dist", "{:.3f}"), {"best_of_k": "best of K"}.get(rule, rule or "-"),
                _cell(s, "waypoint_done"), _cell(s, "log_q", "{:.3f}"),
                f"{res['train_wall_s']:.0f}"]) + " |")
            ch = res.get("chance") or {}
            if not chance_rows:
                chance_rows.append(("random actions", ch.get("random_policy")))
            chance_rows.append((f"{NAMES.get(m, m)} untrained", ch.get("untrained")))
        for label, row in chance_rows:
            rule = None if row is None else row.get("goal_rule")
            lines.append("| " + " | ".join([
                f"*{label}*", _chance_cell(row, "coverage", cov),
                _chance_cell(row, "coverage_cells", "{:.0f}"), _chance_cell(row, "goal_hit"),
                _chance_cell(row, "goal_end"), _chance_cell(row, "goal_steps", "{:.1f}"),
                _chance_cell(row, "goal_dist", "{:.3f}"),
                {"best_of_k": "best of K"}.get(rule, rule or "-")
                if label != "random actions" else "random",
                _chance_cell(row, "waypoint_done"), _chance_cell(row, "log_q", "{:.3f}"),
                ""]) + " |")
        notes: dict[str, list[str]] = {}  # one line per distinct note, naming its methods
        for m, res in r["methods"].items():
            if res.get("note"):
                notes.setdefault(res["note"], []).append(NAMES.get(m, m))
        for text, who in notes.items():
            lines += ["", f"Note ({', '.join(who)}): {text}"]
        if r.get("figure"):
            lines += ["", f"![random-skill paths, {env}]({r['figure']}) (the first seed's "
                      "run of each method, its own draw of skills)"]
        lines.append("")
    return "\n".join(lines)

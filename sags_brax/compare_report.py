"""``sags-brax compare``'s report: ``compare.json`` (every env compared so far, merged
method by method), ``COMPARE.md`` (a table per env with the chance rows and how each row
was made) and the methods' random-skill paths side by side (``figures/compare_<env>.png``).
"""

from __future__ import annotations

import json
import os

from sags_brax import envs, viz
from sags_brax.agent import load
from sags_brax.errors import InputError
from sags_brax.fileio import atomic_write
from sags_brax.methods import METHODS
from sags_brax.provenance import provenance_line
from sags_brax.report import PAGE_NAME
from sags_brax.stats import STD_NAME

NAMES = {"sags": "SAGS", "diayn": "DIAYN", "metra": "METRA"}
ROW_KEYS = ("coverage", "coverage_cells", "goal_hit", "goal_end", "goal_dist", "goal_steps",
            "waypoint_done", "log_q")  # a run's numbers in compare.json, the table's columns


def page_links(result: dict, folder: str) -> str:
    """One Markdown line linking each run's page that exists (relative to ``folder``,
    where the Markdown is), by method; empty if none does."""
    parts = []
    for m, res in result["methods"].items():
        links = [f"[{r['member']}]({_rel_link(r['run_dir'], folder)})" for r in res["runs"]
                 if r.get("run_dir") and os.path.isfile(os.path.join(r["run_dir"], PAGE_NAME))]
        if links:
            parts.append(f"{NAMES.get(m, m)} {', '.join(links)}")
    return f"Each run's page (`sags-brax report`): {'; '.join(parts)}." if parts else ""


def _rel_link(run_dir: str, folder: str) -> str:
    return os.path.relpath(os.path.join(run_dir, PAGE_NAME), folder).replace(os.sep, "/")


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
    atomic_write(report, markdown(everything, folder).encode())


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


def markdown(everything: dict, folder: str | None = None) -> str:
    """COMPARE.md for every env in ``everything`` (``compare.json``'s content); with
    ``folder`` (where it is written), a line per env linking each run's page."""
    # the registry's order (the package's own envs first), then any other
    shown = [e for e in envs.ENV_NAMES if e in everything] + sorted(
        e for e in everything if e not in envs.ENV_NAMES)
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
              f"Cells are mean ± {STD_NAME} over seeds. Goal rule: *planner* = the method's "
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
        links = page_links(r, folder) if folder is not None else ""
        if links:
            lines += ["", links]
        lines.append("")
    return "\n".join(lines)


def check_report(report: str) -> None:
    if not report.endswith(".md"):
        raise InputError(f"--report {report!r} must name a Markdown file (.md)")
    folder = os.path.dirname(os.path.abspath(report))
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise InputError(f"--report {report!r}: {folder!r} is not a folder")

"""``REPORT.md`` of ``sags-brax reproduce``: how it was made (the provenance header), the
per-seed tables (mean +- std and the untrained row), the claims with the trained runs'
and the untrained agent's measurements and verdicts (``reproduce_claims``) and the
figures."""

from __future__ import annotations

import math
import os

from sags_brax.commands.reproduce_claims import DUP_DEG, NOT_SHOWN
from sags_brax.fileio import atomic_write
from sags_brax.provenance import provenance_line
from sags_brax.report import PAGE_NAME
from sags_brax.stats import STD_NAME, mean_std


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
    if "alignment" in g:  # absent where the geometry was skipped (no 2-D position)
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
        m, s = mean_std([row.get(k) for row in rows])
        cells.append("n/a" if not math.isfinite(m) else f"{_fmt(k, m)} ± {_fmt(k, s)}")
    t_m, t_s = mean_std([r.get("train_wall_time") for r in runs])
    lines.append("| **mean ± std** | " + (f"{t_m:.0f} ± {t_s:.0f}" if math.isfinite(t_m)
                                          else "n/a") + " | " + " | ".join(cells) + " |")
    u = res["untrained"].get(str(n))
    if u:
        urow = _row({**u, "seed": "-"}, n)
        lines.append("| untrained | - | " + " | ".join(_fmt(k, urow.get(k)) for k in keys)
                     + " |")
    return "\n".join(lines)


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


def page_links(runs: list[dict], out: str) -> str:
    """A line linking each run's page that exists (``sags-brax report``), relative to
    the report folder ``out``; empty if none does."""
    links = [f"[seed {r['seed']}]({_rel(os.path.join(r['run_dir'], PAGE_NAME), out)})"
             for r in runs if r.get("run_dir")
             and os.path.isfile(os.path.join(r["run_dir"], PAGE_NAME))]
    return f"Each run's page (`sags-brax report`): {', '.join(links)}." if links else ""


def _untrained_cell(c: dict) -> str:
    """The untrained agent's numbers and its verdict by the claim's rule."""
    uv = c.get("untrained_verdict")
    text = c.get("untrained") or "n/a"
    return text if uv is None else f"{text}: {uv}"


def write_report(res: dict, out: str) -> str:
    cfg = res["config"]
    seeds = res["seeds"]
    extra = [f"{k}={v!r}" for k, v in res["overrides"].items() if k not in ("env", "iterations")]
    prov = res.get("provenance")  # None in a metrics.json from before it was recorded
    L = ["# SAGS reproduction report", "", provenance_line(prov), "",
         f"Total wall time {res['wall_time_s'] / 60:.1f} min on "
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
         f"ignores its skill has none). Mean ± {STD_NAME} over seeds; the untrained "
         "row is a freshly initialised agent, the chance level.", ""]
    for n in res["skills"]:
        L += [f"### n = {n}", "", table(res, n), ""]
        links = page_links(res["runs"][str(n)], out)
        L += [links, ""] if links else []
    L += ["## The paper's claims, measured", "",
          "Each claim's rule is applied to the trained runs (*measured*) and to the "
          "untrained agent of the same n (*untrained*: its numbers and verdict). A claim "
          "the untrained agent passes too is **not shown**, whatever the trained runs "
          "score; where the untrained agent partly passes, the verdict says so.", "",
          "| figure | claim | measured | untrained | verdict |", "|---|---|---|---|---|"]
    for c in res["claims"]:
        L.append(f"| {c['figure']} | {_cell(c['claim'])} | {_cell(c['measured'])} | "
                 f"{_cell(_untrained_cell(c))} | **{_cell(c['verdict'])}** "
                 f"({_cell(c['rule'])}) |")
    L.append("")
    bad = [c for c in res["claims"] if c["verdict"].startswith("NOT")]
    if bad:
        L += ["Claims the numbers do not support:", ""] + [
            f"- {c['figure']}: {c['claim']}." for c in bad] + [""]
    unshown = [c for c in res["claims"] if c["verdict"].startswith(NOT_SHOWN)]
    if unshown:
        L += ["Claims not shown (the untrained agent passes them too):", ""] + [
            f"- {c['figure']}: {c['claim']} (trained: {c.get('trained_verdict')})."
            for c in unshown] + [""]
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

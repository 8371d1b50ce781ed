"""The page's pictures and videos: training curves and the stopping rule's checks (PNG,
embedded), the paper's figures that fit the env (reused from ``<run>/figs/`` where
``sags-brax figures`` drew them after the run's eval, else drawn), and the run's videos
(files beside the page; one filmed with ``render``'s defaults where the run has none)."""

from __future__ import annotations

import glob
import os
import tempfile
from urllib.parse import quote

from sags_brax import render, viz
from sags_brax.render import RenderError
from sags_brax.report.page import esc, grid, image, section, video
from sags_brax.report.runs import RunInfo

# The figure kinds of a run's page, in the paper's order; ``viz.skip_reason`` leaves out
# those its env cannot have (latent fields without a 2-D position, planning without one).
FIGURES = ("latent_field", "skill_paths", "interpolation", "random_skills", "planning",
           "waypoints")
CAPTIONS = {
    "latent_field": "Each latent dimension L_i over the position plane, its gradient as "
                    "arrows (the paper's Figs. 1 and 8).",
    "skill_paths": "Paths from the start for chosen skills w = A ⊙ C (Fig. 2).",
    "interpolation": "Attention interpolated from skill 0 to skill 1, acting greedily "
                     "(Figs. 3 and 5).",
    "random_skills": "The coverage map: random skills' paths and the cells they cover "
                     "(Fig. 4).",
    "planning": "Zero-shot planning to targets with the arrival radius: which were reached "
                "and held at the end (Fig. 6).",
    "waypoints": "Planning along waypoints, the path coloured by time (Fig. 7).",
}
CHECKS = ("val_goal_hit", "val_goal_end", "val_goal_steps", "val_coverage")
VIDEO_SUFFIXES = (".mp4", ".gif")


def _png(draw, stem: str = "figure") -> bytes:
    """The PNG bytes that ``draw(path)`` writes (into a temporary folder)."""
    with tempfile.TemporaryDirectory(prefix="sags-report-") as tmp:
        path = draw(os.path.join(tmp, stem))
        with open(path, "rb") as fh:
            return fh.read()


def _fresh(path: str, info: RunInfo) -> bool:
    """Whether the file at ``path`` was written after the run's final eval (not left from
    before a resume)."""
    return os.path.isfile(path) and os.path.getmtime(path) >= os.path.getmtime(
        info.run.eval_path)


# --------------------------------------------------------------------- the curves
def curves_section(infos: list[RunInfo], labels: list[str]) -> str:
    """Training curves (``viz.training_curves``, one line per run) and, where logged,
    the stopping rule's validation checks."""
    logs = [i.metrics for i in infos]
    if not any(logs):
        return section("Training", '<p class="note">No metrics.jsonl records.</p>')
    png = _png(lambda p: viz.training_curves(logs if len(logs) > 1 else logs[0], p,
                                             labels=labels, formats=("png",))[0])
    parts = [image(png, "training curves", "log q, reward, entropy, losses and latent steps "
                   "against env steps, from metrics.jsonl.")]
    if any(k in r for log in logs for r in log for k in CHECKS):
        parts.append(image(_png(lambda p: _checks_figure(logs, labels, p)), "stopping checks",
                           "The stopping rule's checks on validation goals (val_* in "
                           "metrics.jsonl)."))
    return section("Training", *parts)


def _checks_figure(logs: list[list[dict]], labels: list[str], path: str) -> str:
    """The ``val_*`` metrics against env steps, one panel each; returns the PNG's path."""
    from matplotlib.figure import Figure  # matplotlib: heavy, loaded to draw

    fig = Figure(figsize=(3.2 * len(CHECKS), 2.8), layout="constrained")
    for ax, key in zip(fig.subplots(1, len(CHECKS)), CHECKS, strict=True):
        for log, label in zip(logs, labels, strict=True):
            pts = [(r["env_steps"], r[key]) for r in log if key in r]
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(xs, ys, "o-", ms=3, lw=1.2, label=label)
        ax.set_title(key, fontsize=9)
        ax.set_xlabel("env steps", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.25, lw=0.5)
    return viz.save(fig, path, formats=("png",))[0]


# -------------------------------------------------------------------- the figures
def figures_section(agent, info: RunInfo, note, seed: int = 0) -> str:
    """The paper's figures that fit the env, reused or drawn; and the coverage curve of
    ``scripts/coverage_curve.py`` where it was made."""
    n = agent.skills
    saved = {k: os.path.join(info.path, "figs", viz.figure_name(k, n) + ".png") for k in FIGURES}
    missing = tuple(k for k in FIGURES if not _fresh(saved[k], info))
    parts, drawn = [], {}
    with tempfile.TemporaryDirectory(prefix="sags-report-") as tmp:
        if missing:
            note(f"drawing figures: {', '.join(missing)}")
            drawn = viz.paper_figures(agent, tmp, kinds=missing, seed=seed, formats=("png",),
                                      note=note)
        for kind in FIGURES:
            path = drawn[kind][0] if kind in drawn else saved[kind]
            if kind in drawn or _fresh(path, info):
                with open(path, "rb") as fh:
                    parts.append(image(fh.read(), kind, CAPTIONS[kind],
                                       wide=kind == "latent_field" and n > 2))
    curve = os.path.join(info.path, "coverage_curve.png")
    if os.path.isfile(curve):
        with open(curve, "rb") as fh:
            parts.append(image(fh.read(), "coverage curve", "Coverage against env steps "
                               "from the run's checkpoints (scripts/coverage_curve.py)."))
        return section("Figures", grid(parts))
    return section("Figures", grid(parts), '<p class="note">A coverage curve over training: '
                   f"<code>python scripts/coverage_curve.py --run {esc(info.path)}</code> (it "
                   "evaluates the checkpoints kept).</p>")


# --------------------------------------------------------------------- the videos
def run_videos(info: RunInfo) -> list[str]:
    """The run's videos written after its eval, by name."""
    found = [p for s in VIDEO_SUFFIXES for p in glob.glob(os.path.join(info.path, "*" + s))]
    return sorted(p for p in found if _fresh(p, info))


def film_default(agent, info: RunInfo, note) -> str:
    """Film ``render``'s defaults (4 random skills, 200 steps) into ``<run>/render.mp4``;
    returns its path (a ``RenderError`` without GL)."""
    render.gl_backend()
    path = os.path.join(info.path, "render.mp4")
    note(f"filming 4 random skills into {path}")
    render.render_agent(agent, path, random=4)
    return path


def videos_section(agent, info: RunInfo, page_dir: str, make: bool, note) -> str:
    """A ``<video>`` per video of the run (made if it has none and ``make``), its source
    the file, relative to the page's folder ``page_dir``."""
    paths = run_videos(info)
    why = None
    if not paths and make:
        try:
            paths = [film_default(agent, info, note)]
        except (RenderError, OSError) as e:
            why = f"no video could be made: {esc(e)}"
    if not paths:
        why = why or ("no video: the run has none (film one with "
                      f"<code>sags-brax render --run {esc(info.path)}</code>)")
        return section("Videos", f'<p class="note">{why}</p>')
    parts = []
    for p in paths:
        href = os.path.relpath(p, page_dir).replace(os.sep, "/")
        if p.endswith(".gif"):
            parts.append(f'<figure><img src="{esc(quote(href))}" alt="{esc(href)}">'
                         f"<figcaption>{esc(os.path.basename(p))}</figcaption></figure>")
        else:
            parts.append(video(href, os.path.basename(p)))
    return section("Videos", grid(parts))

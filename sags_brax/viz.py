"""The paper's figures (Figs. 1-8) and training curves, drawn with matplotlib.

Every figure function takes an ``Agent`` (or a run's metrics), its options and an output
path, writes one file per format in ``formats`` (PNG and PDF by default; the path's own
extension, if any, is replaced) and returns the paths written, PNG first. Figures are
built on ``matplotlib.figure.Figure`` directly (Agg for PNG): no pyplot, no global state,
safe on a headless machine. Many rollouts are one jitted, vmapped call
(``sags_brax.batched``).

==========================  ===============================================  ==========
function                    what (paper)                                     acting
==========================  ===============================================  ==========
``latent_field``            L_i over (x, y) + gradient arrows (Figs. 1, 8)   -
``skill_paths``             paths for chosen skills, legend A * C (Fig. 2)   alpha 0.01*
``interpolation_paths``     attention from skill i to j (Figs. 3, 5)         greedy
``random_skill_paths``      64 random skills* (Fig. 4)                       alpha 0.01*
``planning_paths``          closed-loop planning to targets (Fig. 6)         alpha 0.01*
``waypoint_path``           planning along waypoints (Fig. 7)                alpha 0.01*
``training_curves``         log q, reward, entropy, losses vs env steps      -
==========================  ===============================================  ==========

(*: Amoeba's; by default the env's ``spec.protocol``: its coverage skills and
temperature, its planning temperature, radius and budget.)

``paper_figures(agent, out_dir)`` draws all of them for one agent, named after the
paper's figures (``figure_name``).

Figures are drawn in the env's own position plane (``env.spec``, read from the rollouts'
``records["pos"]``): inside the arena box for bounded envs (Amoeba's [-1, 1]^2), with
limits from the data and equal aspect for unbounded ones (the suite), and, for 1-D
position planes (halfcheetah), as x against time. The latent-field figures need the
position as the first two features (``spec.goal_dims == (0, 1)``), the planning figures
an env that can plan (``spec.can_plan``); ``paper_figures`` skips the others with a
one-line note (``skip_reason``). Defaults that depend on the env's scale (temperature,
arrival radius, planning budget, number of random skills) come from ``spec.protocol``.
"""

from __future__ import annotations

import math
import os
import sys
from typing import TYPE_CHECKING

import jax
import numpy as np

from sags_brax import batched
from sags_brax.composition import interpolation_weights, mean_directions
from sags_brax.errors import InputError
from sags_brax.planning import check_value, plan_settings
from sags_brax.rundir import RunDir

if TYPE_CHECKING:
    from matplotlib.figure import Figure  # matplotlib: heavy, loaded to draw

FORMATS = ("png", "pdf")
DPI = 100
PAD = 1.06  # axes limits: the arena (or the data) plus 6%

# Fig. 6 targets: 8 points on a circle of radius 0.6; Fig. 7: a 5-waypoint tour. Both in
# units of the arena's half-side (Amoeba's [-1, 1]^2: as written), or of the farthest
# goal distance for unbounded envs (``default_targets``, ``default_waypoints``).
DEFAULT_TARGETS = tuple((round(0.6 * math.cos(a), 3), round(0.6 * math.sin(a), 3))
                        for a in np.arange(8) * math.pi / 4)
DEFAULT_WAYPOINTS = ((0.5, 0.5), (-0.5, 0.6), (-0.6, -0.3), (0.2, -0.6), (0.7, 0.0))

# Figure sizes in inches (the latent field's is per panel, 4 panels a row).
SIZES = {"latent_field": (3.4, 3.0), "skill_paths": (7.5, 5.6), "interpolation": (7.5, 5.6),
         "random_skills": (6.0, 5.6), "planning": (7.2, 5.6), "waypoints": (6.6, 5.6),
         "training_curves": (13.0, 5.8)}

CURVES = (("log_q", "log q(z | Δl)"), ("reward", "reward (mean)"),
          ("reward_abs", "|reward| (mean)"), ("entropy", "policy entropy (nats)"),
          ("q_loss", "Q loss"), ("q_mean", "mean Q"), ("encoder_loss", "encoder loss J_L"),
          ("latent_step", "mean |Δl| per step"))


# ------------------------------------------------------------------------ helpers
def save(fig: Figure, path: str, formats=FORMATS, dpi: int = DPI) -> list[str]:
    """Write ``fig`` as ``<path without extension>.<fmt>`` for each format."""
    root, ext = os.path.splitext(path)
    if ext.lower() not in (".png", ".pdf", ".svg", ".jpg"):
        root = path
    d = os.path.dirname(root)
    if d:
        os.makedirs(d, exist_ok=True)
    out = []
    for fmt in formats:
        p = f"{root}.{fmt}"
        fig.savefig(p, dpi=dpi, format=fmt)
        out.append(p)
    return out


def _figure(w: float, h: float):
    """A matplotlib ``Figure`` (imported here, not with the module: the CLI reads
    ``FIGURE_KINDS`` when it builds its parser, and matplotlib costs 0.3 to 0.45 s)."""
    from matplotlib.figure import Figure  # matplotlib: heavy, loaded to draw

    return Figure(figsize=(w, h), layout="constrained")


def _frame(ax, spec, title: str | None = None, points=()) -> None:
    """Axes in the env's position plane: the arena box (bounded envs); square limits
    around ``points`` (arrays ``[..., P]`` of everything drawn) with equal aspect
    (unbounded); x against the step for a 1-D plane."""
    names = spec.position_names
    if spec.position_size == 1:
        ys = [np.asarray(p, np.float64).reshape(-1) for p in points]
        if spec.bounds is not None:
            lo, hi = float(spec.bounds[0][0]), float(spec.bounds[1][0])
            ax.axhline(lo, color="0.3", lw=1.0)
            ax.axhline(hi, color="0.3", lw=1.0)
        else:
            lo, hi = _span(np.concatenate(ys) if ys else np.zeros(1))
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * PAD
        ax.set_ylim(mid - half, mid + half)
        ax.set_xlabel("step")
        ax.set_ylabel(names[0])
    elif spec.bounds is not None:
        from matplotlib.patches import Circle, Rectangle  # matplotlib: heavy, loaded to draw

        lo, hi = ([float(v) for v in b] for b in spec.bounds)
        ax.add_patch(Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False,
                               lw=1.0, ec="0.3") if spec.reach is None else
                     Circle((0.0, 0.0), spec.reach, fill=False, lw=1.0, ec="0.3"))
        for d, set_lim in enumerate((ax.set_xlim, ax.set_ylim)):
            mid, half = (lo[d] + hi[d]) / 2, (hi[d] - lo[d]) / 2 * PAD
            set_lim(mid - half, mid + half)
        ax.set_aspect("equal")
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
    else:
        xy = np.concatenate([np.asarray(p, np.float64).reshape(-1, 2) for p in points]) \
            if points else np.zeros((1, 2))
        (x0, x1), (y0, y1) = _span(xy[:, 0]), _span(xy[:, 1])
        half = max(x1 - x0, y1 - y0) / 2 * PAD
        ax.set_xlim((x0 + x1) / 2 - half, (x0 + x1) / 2 + half)
        ax.set_ylim((y0 + y1) / 2 - half, (y0 + y1) / 2 + half)
        ax.set_aspect("equal")
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
    ax.grid(alpha=0.25, lw=0.5)
    if title:
        ax.set_title(title, fontsize=10)


def _span(v, least: float = 0.05):
    """``(lo, hi)`` of the finite values ``v``, at least ``least`` wide."""
    v = np.asarray(v, np.float64)
    v = v[np.isfinite(v)]
    lo, hi = (float(v.min()), float(v.max())) if len(v) else (0.0, 0.0)
    if hi - lo < least:
        mid = (lo + hi) / 2
        lo, hi = mid - least / 2, mid + least / 2
    return lo, hi


def _around(points, radius: float):
    """The corners of the squares of ``radius`` around points ``[k, P]``: what the
    arrival circles need to be in view."""
    p = np.asarray(points, np.float64)
    return np.concatenate([p - radius, p + radius])


def skill_label(w) -> str:
    """Legend text for a skill ``w = A * C``: the whole vector for n <= 4, else its
    non-zero entries."""
    w = np.asarray(w, np.float64)
    if w.shape[0] <= 4:
        return "(" + ", ".join(f"{v + 0.0:+.2f}" for v in w) + ")"
    nz = [f"w{i}={v + 0.0:+.2f}" for i, v in enumerate(w) if abs(v) > 1e-6]
    return ", ".join(nz) if nz else "0"


def _xy(p):
    """What to draw of one path ``[T + 1, P]``: (x, y), or (step, x) for a 1-D plane."""
    if p.shape[-1] == 1:
        return np.arange(p.shape[0]), p[:, 0]
    return p[:, 0], p[:, 1]


def _paths(ax, pos, colors, labels=None, lw=1.2, alpha=0.9, marker_end=True):
    """Paths ``pos [B, T + 1, P]`` (``records["pos"]``), the start as a star."""
    for k, p in enumerate(pos):
        xs, ys = _xy(p)
        ax.plot(xs, ys, color=colors[k], lw=lw, alpha=alpha,
                label=None if labels is None else labels[k])
        if marker_end:
            ax.plot(xs[-1], ys[-1], "o", color=colors[k], ms=3.5)
    xs, ys = _xy(pos[0, :1])
    ax.plot(xs[0], ys[0], "k*", ms=9, label=None, zorder=5)


def _target(ax, point, radius: float, color, lw: float = 1.5):
    """A goal of the position plane: its arrival circle, or a band for a 1-D plane."""
    if len(point) == 1:
        ax.axhspan(point[0] - radius, point[0] + radius, color=color, alpha=0.15, lw=0)
        ax.axhline(point[0], color=color, lw=lw, ls="--")
    else:
        from matplotlib.patches import Circle  # matplotlib: heavy, loaded to draw

        ax.add_patch(Circle((point[0], point[1]), radius, fill=False, ec=color, lw=lw))


def _point_label(point) -> str:
    return "(" + ", ".join(f"{v:+.2f}" for v in point) + ")"


def _colors(cmap_name: str, k: int, lo: float = 0.0, hi: float = 1.0):
    from matplotlib import colormaps  # matplotlib: heavy, loaded to draw

    cmap = colormaps[cmap_name]
    if k == 1:
        return [cmap(0.5 * (lo + hi))]
    return [cmap(lo + (hi - lo) * i / (k - 1)) for i in range(k)]


def _legend_axes(fig):
    """``(ax, slot)``: the axes to draw in and, right of them, an empty slot that holds
    their legend, laid out by the constrained layout for fixed-aspect axes ("compressed").
    A legend anchored outside the drawn axes moved with them when their equal aspect
    shrank them and was cut off at the figure's edge (Fig. 6's long labels), and the plain
    constrained layout cut off the y label beside such a legend."""
    fig.set_layout_engine("compressed")
    ax, slot = fig.subplots(1, 2, width_ratios=[1, 0.01])
    slot.axis("off")
    return ax, slot


def _legend(ax, slot, title: str = "A ⊙ C") -> None:
    slot.legend(*ax.get_legend_handles_labels(), loc="center left", fontsize=7, title=title,
                title_fontsize=8, frameon=False)


def _steps(agent, steps):
    return agent.config.episode_length if steps is None else int(steps)


def _or(value, default):
    return default if value is None else value


def skip_reason(spec, kind: str, method=None) -> str | None:
    """Why figure ``kind`` cannot be drawn for an env of ``spec`` and ``method``
    (``sags_brax.methods``; None: SAGS) (None: it can)."""
    if method is not None and kind in ("planning", "waypoints") and not method.can_plan:
        return f"{kind}: skipped, method {method.name} has no zero-shot planner"
    if method is not None and kind == "interpolation" and method.name != "sags":
        return f"{kind}: skipped, attention interpolation is SAGS's (method {method.name})"
    if kind == "latent_field" and spec.goal_dims != (0, 1):
        return (f"{kind}: skipped, {spec.name} with features {spec.feature!r} has no 2-D "
                "position in its features")
    if kind in ("planning", "waypoints") and not spec.can_plan:
        return (f"{kind}: skipped, {spec.name} with features {spec.feature!r} cannot plan "
                "(its features do not hold the position)")
    return None


def _need_planning(spec, kind: str, method=None) -> None:
    reason = skip_reason(spec, kind, method)
    if reason is not None:
        raise InputError(reason)


# ------------------------------------------------------------------ latent fields
def latent_field(agent, path: str, grid: int = 41, arrows: int = 13, formats=FORMATS,
                 dpi: int = DPI) -> list[str]:
    """Figs. 1 and 8: each latent dimension ``L_i`` over the (x, y) plane (the other
    features at ``TaskSpec.field_base()``: at rest, heading 0) as a heat map, with its
    gradient ``dL_i / d(x, y)`` as arrows; one panel per skill. Each panel's title gives
    the coherence of the gradient field (1 = one direction everywhere). The plane spans
    ``batched.extent(spec)`` (the arena). Needs the position as the first two features
    (else ``InputError``)."""
    spec = agent.env.spec
    xy, lat, grads = batched.latent_field(agent, grid)
    lim = batched.extent(spec)
    n = lat.shape[-1]
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    pw, ph = SIZES["latent_field"]
    fig = _figure(pw * cols, ph * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    stride = max(1, (grid - 1) // max(arrows - 1, 1))
    sel = slice(0, grid, stride)
    _, coh = mean_directions(grads)
    for i, ax in enumerate(axes):
        if i >= n:
            ax.set_axis_off()
            continue
        im = ax.imshow(lat[..., i], origin="lower", extent=(-lim, lim, -lim, lim),
                       cmap="viridis", interpolation="bilinear")
        g = grads[sel, sel, i]
        ax.quiver(xy[sel, sel, 0], xy[sel, sel, 1], g[..., 0], g[..., 1], color="white",
                  angles="xy", pivot="mid", width=0.006, alpha=0.9)
        ax.set_title(f"L{i}  (gradient coherence {coh[i]:.2f})", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel(spec.feature_names[0], fontsize=8)
        ax.set_ylabel(spec.feature_names[1], fontsize=8)
        ax.tick_params(labelsize=7)
        fig.colorbar(im, ax=ax, shrink=0.8).ax.tick_params(labelsize=7)
    fig.suptitle(f"Latent space projected onto the (x, y) plane, n = {n}", fontsize=11)
    return save(fig, path, formats, dpi)


# ------------------------------------------------------------------------- paths
def default_skills(n: int) -> np.ndarray:
    """Fig. 2's skills: ``+e_i`` and ``-e_i`` for every skill, and for n = 2 the four
    diagonals ``(+-0.5, +-0.5)``."""
    eye = np.eye(n, dtype=np.float32)
    ws = [s * eye[i] for i in range(n) for s in (1.0, -1.0)]
    if n == 2:
        ws += [np.array([a, b], np.float32) * 0.5 for a in (1, -1) for b in (1, -1)]
    return np.stack(ws)


def _scaled(spec, points) -> np.ndarray:
    """Points given in units of the arena's half-side (``[-1, 1]^P``) in the env's plane:
    mapped into the arena box (bounded envs; an arm's disc of reach: its inscribed
    square), or scaled by half of ``batched.extent``
    (the farthest goal distance) for unbounded ones. Only the first P coordinates."""
    p = np.asarray(points, np.float64)[:, :spec.position_size]
    if spec.reach is not None:  # the disc's inscribed square
        return (p * spec.reach / np.sqrt(2)).astype(np.float32)
    if spec.bounds is not None:
        lo, hi = (np.asarray(b, np.float64) for b in spec.bounds)
        mid, out = (lo + hi) / 2, p * (hi - lo) / 2
        # an arena centred at 0 adds nothing (keeping a -0.0 target's label "-0.00")
        return (out + mid if np.any(mid) else out).astype(np.float32)
    return (p * batched.extent(spec) / 2).astype(np.float32)


def default_targets(spec, seed: int = 0) -> np.ndarray:
    """Fig. 6's targets ``[k, P]``: ``DEFAULT_TARGETS`` in the arena (bounded 2-D envs),
    else goals drawn by the env's protocol (``spec.sample_goals``)."""
    if spec.bounds is not None and spec.position_size == 2:
        return _scaled(spec, DEFAULT_TARGETS)
    return np.asarray(spec.sample_goals(jax.random.PRNGKey(seed),
                                        (len(DEFAULT_TARGETS),)), np.float32)


def default_waypoints(spec) -> np.ndarray:
    """Fig. 7's tour ``[k, P]``: ``DEFAULT_WAYPOINTS`` in the env's plane (``_scaled``)."""
    return _scaled(spec, DEFAULT_WAYPOINTS)


def skill_paths(agent, path: str, skills=None, steps: int | None = None,
                alpha: float | None = None, seed: int = 0, formats=FORMATS,
                dpi: int = DPI) -> list[str]:
    """Fig. 2: paths from the start for chosen skills ``w = A * C`` (``[k, n]``, default
    ``default_skills``) at ``alpha`` (default the protocol's coverage temperature: 0.01
    on Amoeba); the legend is ``A * C``."""
    spec = agent.env.spec
    alpha = _or(alpha, spec.protocol.coverage_alpha)
    if skills is not None:
        w = np.asarray(skills, np.float32)
    elif agent.method.name == "sags":
        w = default_skills(agent.skills)
    else:  # METRA's +-e_i, DIAYN's one-hots
        w = agent.method.basis_skills(agent.skills)
    pos = batched.rollouts(agent, w, _steps(agent, steps), alpha,
                           jax.random.PRNGKey(seed))["pos"]
    fig = _figure(*SIZES["skill_paths"])
    ax, slot = _legend_axes(fig)
    cmap = "tab10" if len(w) <= 10 else "tab20"
    colors = _colors(cmap, len(w), 0.0, 1.0) if len(w) > 1 else ["C0"]
    _paths(ax, pos, colors, [skill_label(v) for v in w])
    _frame(ax, spec, f"Paths for chosen skills, n = {agent.skills} (alpha = {alpha:g})",
           [pos])
    _legend(ax, slot)
    return save(fig, path, formats, dpi)


def interpolation_paths(agent, path: str, i: int = 0, j: int = 1, ci: float = 1.0,
                        cj: float = 1.0, points: int = 11, steps: int | None = None,
                        alpha: float = 0.0, seed: int = 0, formats=FORMATS,
                        dpi: int = DPI) -> list[str]:
    """Figs. 3 and 5: attention interpolated from skill i to skill j,
    ``w(t) = (1 - t) C_i e_i + t C_j e_j`` for ``points`` values of t, acting greedily
    (``alpha = 0``) as the paper did."""
    _, w = interpolation_weights(agent.skills, i, j, ci, cj, points)
    pos = batched.rollouts(agent, w, _steps(agent, steps), alpha,
                           jax.random.PRNGKey(seed))["pos"]
    fig = _figure(*SIZES["interpolation"])
    ax, slot = _legend_axes(fig)
    _paths(ax, pos, _colors("coolwarm", points), [skill_label(v) for v in w])
    how = "greedy" if alpha == 0 else f"alpha = {alpha:g}"
    _frame(ax, agent.env.spec, f"Interpolating attention from skill {i} to skill {j}, "
           f"n = {agent.skills} ({how})", [pos])
    _legend(ax, slot)
    return save(fig, path, formats, dpi)


def random_skill_paths(agent, path: str, count: int | None = None,
                       steps: int | None = None, alpha: float | None = None, seed: int = 0,
                       attention: str = "exp", formats=FORMATS, dpi: int = DPI) -> list[str]:
    """Fig. 4: paths of ``count`` random skills (C uniform +-1, A ~ Exp(1) normalised;
    default count and ``alpha``: the protocol's, 64 and 0.01 on Amoeba), with their
    coverage (``spec.coverage``: the fraction of Amoeba's 20 x 20 cells, or the number of
    cells visited in an unbounded env). Other methods draw from their own prior."""
    fig = _figure(*SIZES["random_skills"])
    draw_random_skills(fig.subplots(), agent, count, steps, alpha, seed, attention)
    return save(fig, path, formats, dpi)


def draw_random_skills(ax, agent, count: int | None = None, steps: int | None = None,
                       alpha: float | None = None, seed: int = 0, attention: str = "exp",
                       title: str | None = None) -> dict:
    """Fig. 4's paths on axes ``ax`` (``random_skill_paths``; the comparison figure puts
    several agents side by side). Returns the coverage (``spec.coverage``)."""
    spec = agent.env.spec
    count = int(_or(count, spec.protocol.coverage_skills))
    alpha = _or(alpha, spec.protocol.coverage_alpha)
    k_z, k_run = jax.random.split(jax.random.PRNGKey(seed))
    a, c = agent.method.sample(k_z, count, attention)  # attention: SAGS's sampler
    w = np.asarray(a * c)
    pos = batched.rollouts(agent, w, _steps(agent, steps), alpha, k_run)["pos"]
    _paths(ax, pos, _colors("hsv", count, 0.0, 0.95), lw=0.9, alpha=0.75, marker_end=False)
    cov = spec.coverage(pos)
    cov_text = (f"coverage {cov['coverage']:.2f}" if spec.bounds is not None else
                f"{cov['coverage_cells']} cells of side {spec.protocol.cell:g}")
    head = f"{count} random skills, n = {agent.skills} (alpha = {alpha:g})" \
        if title is None else title
    _frame(ax, spec, f"{head}; {cov_text}", [pos])
    return cov


def planning_paths(agent, path: str, targets=None, max_steps: int | None = None,
                   alpha: float | None = None, radius: float | None = None,
                   rule: str | None = None, seed: int = 0, formats=FORMATS,
                   dpi: int = DPI) -> list[str]:
    """Fig. 6: closed-loop planning (Algorithm 2) from the start to each target (``[k, P]``
    points of the position plane, default ``default_targets``; circles of the arrival
    radius), a fresh start for each, ``max_steps`` steps at ``alpha`` (defaults: the
    protocol's, 400 steps, alpha 0.01 and radius 0.05 on Amoeba)."""
    spec = agent.env.spec
    _need_planning(spec, "planning", agent.method)
    max_steps = check_value("steps", _or(max_steps, spec.protocol.goal_steps), "max_steps")
    settings = plan_settings(spec.protocol, radius, alpha, rule)
    alpha, radius = settings.alpha, settings.radius
    tg = default_targets(spec, seed) if targets is None else spec.check_points(targets,
                                                                               "target")
    recs, reached = batched.plans(agent, tg[:, None], max_steps, settings,
                                  jax.random.PRNGKey(seed))
    pos = recs["pos"]
    fig = _figure(*SIZES["planning"])
    ax, slot = _legend_axes(fig)
    colors = _colors("tab10", len(tg)) if len(tg) <= 10 else _colors("hsv", len(tg), 0, .95)
    final = np.linalg.norm(pos[:, -1] - tg, axis=-1)
    labels = [f"{_point_label(p)}: " + (f"hit at {r}" if r >= 0 else "miss") +
              (", stays" if d < radius else "") for p, r, d in
              zip(tg, reached[:, 0], final, strict=True)]
    _paths(ax, pos, colors, labels)
    for k, p in enumerate(tg):
        _target(ax, p, radius, colors[k])
    hit = int(np.sum(reached[:, 0] >= 0))
    _frame(ax, spec, f"Planning to targets, n = {agent.skills} (alpha = {alpha:g}): "
           f"{hit}/{len(tg)} reached, {int(np.sum(final < radius))} there at the end",
           [pos, _around(tg, radius)])
    _legend(ax, slot, "target")
    return save(fig, path, formats, dpi)


def waypoint_path(agent, path: str, waypoints=None, max_steps: int = 1000,
                  alpha: float | None = None, radius: float | None = None,
                  rule: str | None = None, seed: int = 0, formats=FORMATS,
                  dpi: int = DPI) -> list[str]:
    """Fig. 7: closed-loop planning along ``waypoints`` (``[k, P]``, default
    ``default_waypoints``; numbered circles); the path is coloured by time. ``alpha`` and
    ``radius`` default to the protocol's (0.01 and 0.05 on Amoeba)."""
    spec = agent.env.spec
    _need_planning(spec, "waypoints", agent.method)
    check_value("steps", max_steps, "max_steps")
    settings = plan_settings(spec.protocol, radius, alpha, rule)
    alpha, radius = settings.alpha, settings.radius
    wp = default_waypoints(spec) if waypoints is None else spec.check_points(waypoints,
                                                                             "waypoint")
    recs, reached = batched.plans(agent, wp[None], max_steps, settings,
                                  jax.random.PRNGKey(seed))
    pos, reached = recs["pos"][0], reached[0]
    xs, ys = _xy(pos)
    xy = np.stack([xs, ys], axis=-1)
    fig = _figure(*SIZES["waypoints"])
    ax = fig.subplots()
    seg = np.stack([xy[:-1], xy[1:]], axis=1)
    from matplotlib.collections import LineCollection  # matplotlib: heavy, loaded to draw

    lc = LineCollection(seg, cmap="viridis", lw=1.6)
    lc.set_array(np.arange(len(seg)))
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, shrink=0.8, label="step")
    ax.plot(xy[0, 0], xy[0, 1], "k*", ms=9)
    for k, p in enumerate(wp):
        ok = reached[k] >= 0
        _target(ax, p, radius, "tab:red" if not ok else "k")
        at = (p[0], p[1]) if len(p) == 2 else (reached[k] if ok else 0, p[0])
        ax.annotate(f"{k + 1}" + (f" @{reached[k]}" if ok else " (missed)"), at,
                    xytext=(6, 6), textcoords="offset points", fontsize=8)
    if spec.position_size == 1:
        ax.set_xlim(0, len(pos) - 1)
    done = int(np.sum(reached >= 0))
    _frame(ax, spec, f"Following {len(wp)} waypoints, n = {agent.skills} (alpha = "
           f"{alpha:g}): {done}/{len(wp)} reached", [pos, _around(wp, radius)])
    return save(fig, path, formats, dpi)

# ----------------------------------------------------------------- training curves
def _as_runs(runs, labels):
    if isinstance(runs, str):
        runs = [runs]
    elif isinstance(runs, list) and runs and isinstance(runs[0], dict):
        runs = [runs]
    logs, names = [], []
    for k, r in enumerate(runs):
        logs.append(RunDir(r).metrics() if isinstance(r, str) else list(r))
        names.append(labels[k] if labels else (os.path.basename(os.path.normpath(r))
                                               if isinstance(r, str) else f"run {k}"))
    return logs, names


def training_curves(runs, path: str, labels=None, title: str | None = None,
                    formats=FORMATS, dpi: int = DPI) -> list[str]:
    """Training curves against env steps: log q, reward, |reward|, policy entropy, Q loss,
    mean Q, encoder loss, latent step. ``runs``: a run directory, one run's list of
    metric records (``agent.metrics``), or a list of either (one line each, ``labels``)."""
    logs, names = _as_runs(runs, labels)
    fig = _figure(*SIZES["training_curves"])
    axes = fig.subplots(2, 4).ravel()
    colors = _colors("tab10", max(len(logs), 1), 0.0, 1.0) if len(logs) > 1 else ["C0"]
    for ax, (key, name) in zip(axes, CURVES, strict=False):
        drawn = False
        for k, log in enumerate(logs):
            pts = [(r["env_steps"], r[key]) for r in log if key in r and "env_steps" in r]
            if not pts:
                continue
            x, y = np.asarray(pts, np.float64).T
            ax.plot(x, y, color=colors[k], lw=1.2, label=names[k])
            drawn = True
        if not drawn:
            ax.text(0.5, 0.5, "not logged", ha="center", va="center", transform=ax.transAxes)
        elif key == "q_loss" and all(r.get(key, 1) > 0 for log in logs for r in log):
            ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("env steps", fontsize=8)
        ax.tick_params(which="both", labelsize=7)
        ax.grid(alpha=0.25, lw=0.5)
    if len(logs) > 1:
        axes[0].legend(fontsize=7, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    return save(fig, path, formats, dpi)


# ------------------------------------------------------------------------ all of it
def figure_name(kind: str, n: int) -> str:
    """File stem of a figure kind for an n-skill agent, after the paper's numbering:
    latent fields are Fig. 1 at n = 2 and Fig. 8 otherwise, interpolations Fig. 3 at
    n = 2 and Fig. 5 otherwise."""
    stems = {"latent_field": "fig1_latent_field" if n == 2 else "fig8_latent_field",
             "skill_paths": "fig2_skill_paths",
             "interpolation": "fig3_interpolation" if n == 2 else "fig5_interpolation",
             "random_skills": "fig4_random_skills",
             "planning": "fig6_planning",
             "waypoints": "fig7_waypoints",
             "training_curves": "training_curves"}
    if kind not in stems:
        raise InputError(f"unknown figure kind {kind!r}; allowed: {', '.join(stems)}")
    return f"{stems[kind]}_n{n}"


FIGURE_KINDS = ("latent_field", "skill_paths", "interpolation", "random_skills", "planning",
                "waypoints", "training_curves")


def paper_figures(agent, out_dir: str, metrics=None, kinds=FIGURE_KINDS, seed: int = 0,
                  formats=FORMATS, dpi: int = DPI, progress=None,
                  options=None, note=None) -> dict[str, list[str]]:
    """Draw every figure kind for ``agent`` into ``out_dir``; ``metrics`` (records or a
    run directory) for the training curves, which are skipped without them. ``options``:
    ``{kind: {keyword: value}}`` passed on to that kind's function (e.g.
    ``{"waypoints": {"max_steps": 600}}``). Returns ``{kind: paths}``. ``progress(kind)``
    is called before each figure if given. Kinds the env cannot have (``skip_reason``:
    latent fields without a 2-D position in the features, planning without a position
    to plan to) are skipped with a one-line ``note(text)`` (default: printed to stderr)."""
    n = agent.skills
    spec = agent.env.spec
    fns = {"latent_field": latent_field, "skill_paths": skill_paths,
           "interpolation": interpolation_paths, "random_skills": random_skill_paths,
           "planning": planning_paths, "waypoints": waypoint_path}
    options = options or {}
    bad = sorted(set(options) - set(FIGURE_KINDS))
    if bad:
        raise InputError(f"options for unknown figure kinds {bad}; allowed: "
                         f"{', '.join(FIGURE_KINDS)}")
    if note is None:
        def note(text):
            print(text, file=sys.stderr)
    out = {}
    for kind in kinds:
        if kind not in FIGURE_KINDS:
            raise InputError(f"unknown figure kind {kind!r}; allowed: "
                             f"{', '.join(FIGURE_KINDS)}")
        if (kind == "training_curves" and not metrics) or (kind == "interpolation" and n < 2):
            continue
        reason = skip_reason(spec, kind, agent.method)
        if reason is not None:
            note(reason)
            continue
        if progress is not None:
            progress(kind)
        path = os.path.join(out_dir, figure_name(kind, n))
        kw = {"formats": formats, "dpi": dpi, **options.get(kind, {})}
        if kind == "training_curves":
            out[kind] = training_curves(metrics, path, **{"title": f"Training, n = {n}", **kw})
        elif kind == "latent_field":
            out[kind] = latent_field(agent, path, **kw)
        else:
            out[kind] = fns[kind](agent, path, **{"seed": seed, **kw})
    return out

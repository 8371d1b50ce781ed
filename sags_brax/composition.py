"""Skill geometry, measured: gradient angles, near-duplicate skills, composition.

The paper's claims about its figures, turned into numbers:

- Fig. 1 (n = 2): "the gradients of the two skills are orthogonal". ``gradient_angle``:
  at each point of a grid, the angle between the lines of ``grad L_0`` and ``grad L_1``
  (0 to 90 degrees; a skill's sign is arbitrary since ``C = +-1`` are both sampled), and
  its mean. 90 = orthogonal. ``skill_geometry`` adds the same over the interior only and
  the angle between the two skills' mean gradient directions (``mean_directions``).
- Fig. 2: "skills ... line up with the gradients". ``alignment_deg``: the angle between a
  one-hot skill's displacement (``w = +-e_i``) and ``+-`` the mean gradient direction of
  ``L_i``. 0 = along the gradient, 90 = chance.
- Fig. 8 (n = 8): "some of the skills converged to being nearly identical".
  ``direction_similarity``: each skill's mean gradient direction, the pairwise ``|cos|``
  between them, the smallest angle between two skills' lines and how many pairs are
  within ``dup_deg``; and ``field_correlation``, the ``|corr|`` of two latent fields over
  the grid. Note the geometry: n lines in the plane cannot all be more than 180/n degrees
  apart, so at n = 8 some pair is always within 22.5 degrees (``|cos| >= 0.924``).
- Figs. 3 and 5: skills "combine in a semantically meaningful way, with direction being
  interpolated". ``composition_score``: for attention interpolated from skill i to skill j,
  ``w(t) = (1 - t) C_i e_i + t C_j e_j``, the headings of the displacements (final - start)
  must turn monotonically from skill i's heading to skill j's along the shorter arc; the
  fraction of steps that do, and the mean angular error against the heading interpolated
  linearly along that arc.

Pure numpy functions take displacements, gradients or latents; ``agent_*`` wrappers run
the rollouts (batched, greedy by default) and call them. Displacements are read from the
rollouts' positions (``records["pos"]``, the env's position plane) and the gradients are
taken with respect to the position features, so the agent measures need an env whose
features start with a 2-D position (``spec.goal_dims == (0, 1)``: Amoeba, the planar body,
ant or humanoid with ``xy`` features); ``skill_geometry`` returns only a one-line
``note`` for other specs (halfcheetah's 1-D plane, ``obs`` features). Lengths scale with
the env (``batched.extent``: 1 on Amoeba, where the numbers are as first defined).
"""

from __future__ import annotations

import itertools

import jax
import numpy as np

from sags_brax import batched
from sags_brax.errors import InputError

SIGNS = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))
_EPS = 1e-9


# --------------------------------------------------------------------------- angles
def wrap_angle(a):
    """Wrap radians to [-pi, pi)."""
    return (np.asarray(a, np.float64) + np.pi) % (2 * np.pi) - np.pi


def headings(disp) -> np.ndarray:
    """Headings (radians) of displacements ``[..., 2]``."""
    d = np.asarray(disp, np.float64)
    return np.arctan2(d[..., 1], d[..., 0])


def arc_interpolation(theta0, theta1, t) -> np.ndarray:
    """Heading interpolated linearly from ``theta0`` to ``theta1`` along the shorter arc,
    at fractions ``t`` (not wrapped)."""
    return np.asarray(theta0) + np.asarray(t, np.float64) * wrap_angle(
        np.asarray(theta1) - np.asarray(theta0))


def _unit(v):
    """``(v / |v|, |v|)`` along the last axis."""
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, _EPS), n[..., 0]


def line_angle_deg(u, v) -> np.ndarray:
    """Angle in degrees between the lines of vectors ``u`` and ``v`` (``[..., 2]``), in
    [0, 90]: the sign of either vector does not matter."""
    uu, _ = _unit(u)
    vv, _ = _unit(v)
    c = np.clip(np.abs(np.sum(uu * vv, axis=-1)), 0.0, 1.0)
    return np.degrees(np.arccos(c))


def vector_angle_deg(u, v) -> np.ndarray:
    """Angle in degrees between vectors ``u`` and ``v`` (``[..., 2]``), in [0, 180]."""
    uu, _ = _unit(u)
    vv, _ = _unit(v)
    c = np.clip(np.sum(uu * vv, axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(c))


# -------------------------------------------------------------- gradient geometry
INTERIOR = 0.7  # |x|, |y| <= this (times the arena's half-side): the interior of the arena
#                for gradient_angle_interior
MIN_DISP = 0.05  # an interpolation endpoint that moved less (times batched.extent) is
#                  ambiguous in agent_composition


def gradient_angle(grads, min_norm: float = 1e-6) -> dict:
    """Angle between the two latent dimensions' gradients, ``grads [..., 2, 2]`` (points,
    skill, xy), for n = 2. Points where either gradient is below ``min_norm`` are left
    out. ``mean_deg``: mean line angle (0 to 90, 90 = orthogonal); ``signed_mean_deg``:
    mean angle between the vectors themselves (0 to 180)."""
    g = np.asarray(grads, np.float64).reshape(-1, *np.shape(grads)[-2:])
    if g.shape[1:] != (2, 2):
        raise InputError(f"gradient_angle needs n = 2 gradients [..., 2, 2], got {g.shape}")
    ok = np.all(np.linalg.norm(g, axis=-1) > min_norm, axis=-1)
    if not ok.any():
        return {"mean_deg": float("nan"), "median_deg": float("nan"),
                "signed_mean_deg": float("nan"), "points": 0}
    line = line_angle_deg(g[ok, 0], g[ok, 1])
    return {"mean_deg": float(np.mean(line)), "median_deg": float(np.median(line)),
            "signed_mean_deg": float(np.mean(vector_angle_deg(g[ok, 0], g[ok, 1]))),
            "points": int(ok.sum())}


def mean_directions(grads):
    """Each skill's mean gradient direction over the points of ``grads [..., n, 2]``: the
    mean of the unit gradients, normalised. Returns ``(directions [n, 2], coherence [n])``,
    coherence = length of the mean unit gradient (1: the field points the same way
    everywhere, 0: no common direction)."""
    g = np.asarray(grads, np.float64)
    g = g.reshape(-1, *g.shape[-2:])
    u, _ = _unit(g)
    m = u.mean(axis=0)
    d, coh = _unit(m)
    return d, coh


def direction_similarity(grads, dup_deg: float = 10.0) -> dict:
    """Pairwise similarity of the skills' mean gradient directions, ``grads [..., n, 2]``.

    ``cos``: the signed cosine matrix; ``max_abs_cos`` and ``pair``: the most similar
    pair; ``min_line_angle_deg``: the smallest angle between two skills' lines;
    ``even_spread_deg = 180 / n``, the largest that smallest angle can be;
    ``near_duplicates``: the pairs within ``dup_deg`` degrees; ``distinct_directions``:
    how many different lines the skills form at that tolerance."""
    d, coh = mean_directions(grads)
    n = d.shape[0]
    cos = d @ d.T
    out = {"cos": cos.round(4).tolist(), "coherence": coh.round(4).tolist(),
           "even_spread_deg": 180.0 / n, "dup_deg": dup_deg}
    if n < 2:
        return {**out, "max_abs_cos": float("nan"), "pair": None,
                "min_line_angle_deg": float("nan"), "near_duplicates": [],
                "distinct_directions": n}
    pairs = list(itertools.combinations(range(n), 2))
    ang = {p: float(line_angle_deg(d[p[0]], d[p[1]])) for p in pairs}
    best = min(pairs, key=lambda p: ang[p])
    return {**out, "max_abs_cos": float(abs(cos[best])), "pair": list(best),
            "min_line_angle_deg": ang[best],
            "near_duplicates": [list(p) for p in pairs if ang[p] < dup_deg],
            "distinct_directions": distinct_directions(d, dup_deg)}


def distinct_directions(directions, tol_deg: float = 10.0) -> int:
    """How many distinct lines the directions ``[n, 2]`` form: single-linkage clusters of
    their angles modulo 180 degrees, joined when within ``tol_deg``."""
    d = np.asarray(directions, np.float64)
    phi = np.sort(np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180.0)
    if len(phi) < 2:
        return len(phi)
    gaps = np.diff(np.concatenate([phi, phi[:1] + 180.0]))
    return max(1, int(np.sum(gaps > tol_deg)))


def field_correlation(latents) -> np.ndarray:
    """``|corr(L_i, L_j)|`` over the points of ``latents [..., n]``: ``[n, n]``. Two skills
    whose latent fields are the same up to scale, offset and sign score 1."""
    lat = np.asarray(latents, np.float64).reshape(-1, np.shape(latents)[-1])
    lat = lat - lat.mean(axis=0)
    sd = np.sqrt((lat ** 2).sum(axis=0))
    c = (lat.T @ lat) / np.maximum(np.outer(sd, sd), _EPS)
    return np.abs(c)


def alignment_deg(disp, directions) -> np.ndarray:
    """Angle in degrees (0 to 180) between displacements and expected directions, both
    ``[..., 2]``."""
    return vector_angle_deg(disp, directions)


# ------------------------------------------------------------------- composition
def composition_score(disp, t=None, tol_deg: float = 1.0, min_arc_deg: float = 20.0,
                      max_arc_deg: float = 170.0, min_disp: float = 0.05) -> dict:
    """Score one interpolation: ``disp [T, 2]`` are the displacements at attention
    fractions ``t [T]`` (default ``linspace(0, 1, T)``) from skill i (t = 0) to j (t = 1).

    The expected path is the shorter arc from heading(disp[0]) to heading(disp[-1]).
    ``monotone_fraction``: the fraction of the T - 1 steps whose heading change goes the
    arc's way (a change within ``tol_deg`` of zero counts as monotone; a step larger than
    180 degrees cannot be told apart and counts as not). ``mean_error_deg``: the mean
    |heading - linear interpolation along the arc| over the interior points (the endpoints
    match by construction); ``relative_error``: that error over the arc. ``ambiguous``:
    nothing to interpolate or no way to tell how, so leave it out of a summary: the two
    endpoints head within ``min_arc_deg`` of each other (an agent that ignores its skill
    would score perfectly), more than ``max_arc_deg`` apart (the shorter arc is ill
    defined), or an endpoint moved less than ``min_disp``.
    """
    d = np.asarray(disp, np.float64)
    if d.ndim != 2 or d.shape[1] != 2 or d.shape[0] < 2:
        raise InputError(f"disp must be [T >= 2, 2], got shape {d.shape}")
    T = d.shape[0]
    t = np.linspace(0.0, 1.0, T) if t is None else np.asarray(t, np.float64)
    h = headings(d)
    arc = float(wrap_angle(h[-1] - h[0]))
    tol = np.radians(tol_deg)
    steps = wrap_angle(np.diff(h))
    if abs(arc) <= tol:
        mono = np.abs(steps) <= tol
    else:
        mono = np.sign(arc) * steps >= -tol
    expected = arc_interpolation(h[0], h[-1], t)
    err = np.abs(wrap_angle(h - expected))
    inner = err[1:-1] if T > 2 else err
    norms = np.linalg.norm(d, axis=-1)
    arc_deg = abs(np.degrees(arc))
    ambiguous = bool(arc_deg < min_arc_deg or arc_deg > max_arc_deg
                     or min(norms[0], norms[-1]) < min_disp)
    err_deg = float(np.degrees(np.mean(inner)))
    return {"monotone_fraction": float(np.mean(mono)), "mean_error_deg": err_deg,
            "relative_error": err_deg / max(arc_deg, 1e-9),
            "arc_deg": float(np.degrees(arc)), "ambiguous": ambiguous,
            "headings_deg": np.degrees(h).round(2).tolist(),
            "min_disp": float(norms.min())}


def interpolation_weights(n: int, i: int, j: int, ci: float = 1.0, cj: float = 1.0,
                          points: int = 11):
    """``t`` ``[points]`` and ``w(t) = (1 - t) C_i e_i + t C_j e_j`` ``[points, n]``."""
    if not (0 <= i < n and 0 <= j < n and i != j):
        raise InputError(f"skills i={i}, j={j} must be two different indices in [0, {n})")
    t = np.linspace(0.0, 1.0, points, dtype=np.float32)
    w = np.zeros((points, n), np.float32)
    w[:, i] = (1 - t) * ci
    w[:, j] = t * cj
    return t, w


def summarize_composition(scores: list[dict]) -> dict:
    """Mean ``monotone_fraction``, ``mean_error_deg`` and ``relative_error`` over the
    unambiguous scores; ``all_monotone``: the fraction of those monotone at every step;
    ``scored`` / ``ambiguous``: how many were / were not scored."""
    ok = [s for s in scores if not s["ambiguous"]]
    nan = float("nan")
    return {"monotone_fraction": float(np.mean([s["monotone_fraction"] for s in ok])) if ok
            else nan,
            "mean_error_deg": float(np.mean([s["mean_error_deg"] for s in ok])) if ok else nan,
            "relative_error": float(np.mean([s["relative_error"] for s in ok])) if ok else nan,
            "all_monotone": float(np.mean([s["monotone_fraction"] == 1.0 for s in ok])) if ok
            else nan,
            "scored": len(ok), "ambiguous": len(scores) - len(ok)}


# ------------------------------------------------------------------ agent wrappers
def agent_composition(agent, pairs=None, signs=SIGNS, points: int = 11, steps: int = 50,
                      alpha: float = 0.0, key=None, **score_kw) -> dict:
    """Composition of an agent's skills: for each pair ``(i, j)`` (default all pairs) and
    sign choice ``(C_i, C_j)``, roll out ``w(t)`` at ``points`` values of t (greedy by
    default, all in one batch) for ``steps`` steps from the origin and score the
    displacements (in the position plane) with ``composition_score``. ``steps`` is kept
    short (50 steps reach at most 1.0 from the origin on Amoeba) so that walls do not bend
    the headings. ``min_disp`` defaults to ``MIN_DISP * batched.extent(spec)``."""
    n = agent.skills
    if n < 2:
        raise InputError("composition needs at least 2 skills")
    spec = agent.env.spec
    if spec.position_size != 2:
        raise InputError(f"composition measures headings in a 2-D position plane; "
                         f"{spec.name}'s is {spec.position_size}-D")
    score_kw.setdefault("min_disp", MIN_DISP * batched.extent(spec))
    pairs = list(itertools.combinations(range(n), 2)) if pairs is None else \
        [tuple(p) for p in pairs]
    cases = [(i, j, ci, cj) for (i, j) in pairs for (ci, cj) in signs]
    ws = [interpolation_weights(n, i, j, ci, cj, points)[1] for (i, j, ci, cj) in cases]
    t = np.linspace(0.0, 1.0, points)
    pos = batched.rollouts(agent, np.concatenate(ws), steps, alpha, key)["pos"]
    disp = (pos[:, -1] - pos[:, 0]).reshape(len(cases), points, 2)
    scores = []
    for (i, j, ci, cj), d in zip(cases, disp, strict=True):
        s = composition_score(d, t, **score_kw)
        scores.append({"i": i, "j": j, "ci": ci, "cj": cj, **s})
    return {**summarize_composition(scores), "points": points, "steps": steps,
            "alpha": alpha, "cases": scores}


def agent_gradients(agent, grid: int = 21):
    """``(xy, latents, grads)`` of the agent's encoder on a ``grid x grid`` lattice of the
    position features (``batched.latent_field``: the arena, or twice the farthest goal
    distance)."""
    return batched.latent_field(agent, grid)


def agent_alignment(agent, grads=None, steps: int = 50, alpha: float = 0.0, key=None,
                    grid: int = 21) -> dict:
    """Do one-hot skills move along their latent gradients? For each skill i and sign C,
    the angle between the displacement of ``w = C e_i`` (``steps`` steps from the origin)
    and ``C`` times the mean gradient direction of ``L_i``."""
    if grads is None:
        grads = agent_gradients(agent, grid)[2]
    d, _ = mean_directions(grads)
    n = agent.skills
    eye = np.eye(n, dtype=np.float32)
    w = np.concatenate([eye, -eye])
    pos = batched.rollouts(agent, w, steps, alpha, key)["pos"]
    disp = pos[:, -1] - pos[:, 0]
    expect = np.concatenate([d, -d])
    ang = alignment_deg(disp, expect)
    return {"mean_deg": float(np.mean(ang)), "per_skill_deg": ang.round(2).tolist(),
            "steps": steps, "alpha": alpha}


def geometry_skip_reason(spec) -> str | None:
    """Why ``skill_geometry`` cannot measure an env of ``spec`` (None: it can)."""
    if spec.goal_dims != (0, 1):
        return (f"skill geometry skipped: {spec.name} with features {spec.feature!r} has no "
                "2-D position in its features")
    return None


def skill_geometry(agent, grid: int = 21, key=None, composition_kw=None) -> dict:
    """Every measure of this module for one agent, as a JSON-ready dict; for an env whose
    features hold no 2-D position only ``{"skills", "grid", "note"}``
    (``geometry_skip_reason``)."""
    key = jax.random.PRNGKey(0) if key is None else key
    k1, k2 = jax.random.split(key)
    spec = agent.env.spec
    out = {"skills": agent.skills, "grid": grid}
    reason = geometry_skip_reason(spec)
    if reason is not None:
        return {**out, "note": reason}
    xy, lat, grads = agent_gradients(agent, grid)
    if agent.skills == 2:
        out["gradient_angle"] = gradient_angle(grads)
        if spec.bounds is not None:
            # Away from the walls, where the clipped dynamics leave one direction untried.
            inner = np.max(np.abs(np.asarray(xy)), axis=-1) <= INTERIOR * batched.extent(spec)
            out["gradient_angle_interior"] = gradient_angle(np.asarray(grads)[inner])
        # The skills' overall directions: the line angle between their mean gradients.
        d, _ = mean_directions(grads)
        out["mean_direction_angle_deg"] = float(line_angle_deg(d[0], d[1]))
    if agent.skills >= 2:
        out["direction_similarity"] = direction_similarity(grads)
        fc = field_correlation(lat)
        off = fc[~np.eye(agent.skills, dtype=bool)]
        out["field_correlation_max"] = float(off.max())
        out["composition"] = agent_composition(agent, key=k1, **(composition_kw or {}))
    out["alignment"] = agent_alignment(agent, grads, key=k2)
    return out

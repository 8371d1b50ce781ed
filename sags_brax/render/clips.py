"""``Clip``: one rollout as the camera needs it, and checking what is asked to be filmed.

A clip holds the model's ``qpos`` per frame, the body's floor position per frame (the
spec's position plane, a 1-D plane padded with y = 0) where the trail is drawn, and
optionally targets (a goal, or waypoints in order) with the radius they are drawn at.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sags_brax.errors import InputError
from sags_brax.planning import check_value
from sags_brax.render.common import RenderError
from sags_brax.render.scene import on_floor


@dataclasses.dataclass
class Clip:
    """One filmed rollout: ``qpos [T, nq]``, floor positions ``pos [T, 2]``, optional
    ``targets [k, 2]`` (a goal is ``k = 1``; waypoints in order) drawn at ``radius``."""

    qpos: np.ndarray
    pos: np.ndarray
    targets: np.ndarray | None = None
    radius: float = 0.05
    label: str = ""

    def __len__(self) -> int:
        return len(self.qpos)

    def reached(self) -> np.ndarray:
        """First step each target was reached, as the planner counts (in order), or -1."""
        if self.targets is None:
            return np.zeros(0, np.int64)
        k, i = len(self.targets), 0
        out = -np.ones(k, np.int64)
        for t, p in enumerate(self.pos):
            if np.linalg.norm(p - self.targets[i]) < self.radius:
                if out[i] < 0:
                    out[i] = t
                if i == k - 1:
                    break
                i += 1
        return out

    def cut(self, n: int) -> Clip:
        """The clip's first ``n`` frames."""
        return dataclasses.replace(self, qpos=self.qpos[:n], pos=self.pos[:n])


def check_points(points, what: str, spec) -> np.ndarray:
    """``[k, P]`` finite points of ``spec``'s position plane inside its bounds, else a
    one-line ``RenderError``."""
    try:
        return spec.check_points(points, what).astype(np.float64)
    except InputError as e:
        raise RenderError(str(e)) from None


def check_goal(goal, spec) -> np.ndarray:
    g = check_points(goal, "goal", spec)
    if len(g) != 1:
        raise RenderError(f"a goal is one point ({', '.join(spec.position_names)}), got "
                          f"{len(g)}")
    return g


def check_skill(w, skills: int) -> np.ndarray:
    """A skill ``w = A * C`` with ``skills`` entries, L1-normalised (as the attention is)."""
    arr = np.asarray(w, np.float64).reshape(-1)
    if arr.shape[0] != skills:
        raise RenderError(f"skill {arr.tolist()} has {arr.shape[0]} entries; this agent has "
                          f"{skills} skills")
    if not np.all(np.isfinite(arr)):
        raise RenderError(f"skill {arr.tolist()} must be finite numbers")
    total = np.abs(arr).sum()
    if total == 0:
        raise RenderError("skill is all zeros: w = A * C needs some attention")
    return arr / total


def as_items(v, depth: int) -> list:
    """One ``depth``-D item (a goal: 1-D; a route: 2-D) or a list of them, as a list."""
    if v is None or (isinstance(v, (list, tuple)) and len(v) == 0):
        return []
    if isinstance(v, (int, float, np.number)) or (isinstance(v, np.ndarray) and v.ndim == 0):
        # a 1-D plane's scalar goal
        return [np.atleast_1d(np.asarray(v, np.float64))]
    if not (isinstance(v, (list, tuple)) and any(x is None for x in v)):
        try:
            arr = np.asarray(v, np.float64)
        except (ValueError, TypeError):  # ragged: a list of items of different sizes
            arr = None
        if arr is not None and arr.ndim == depth:
            return [arr]
        if arr is not None and arr.ndim == depth + 1:
            return list(arr)
    return [None if x is None else np.asarray(x, np.float64) for x in v]


def _rollouts(rollouts) -> list:
    """One rollout (a ``qpos [T, nq]`` array or a records dict) or several, as a list."""
    if isinstance(rollouts, dict):
        return [rollouts]
    if not isinstance(rollouts, (list, tuple)):
        arr = np.asarray(rollouts)
        return [arr] if arr.ndim == 2 else list(arr)
    return list(rollouts)


def make_clips(rollouts, goals, waypoints, radius: float, spec, nq: int) -> list[Clip]:
    """Clips of ``rollouts`` (each ``qpos [T, nq]`` or a rollout's records: a dict with
    ``qpos`` and ``pos``) with their targets: ``goals`` / ``waypoints`` None, one item for
    every rollout, or one (or None) per rollout. Without records the position is the
    first ``P`` entries of ``qpos`` (the torso's x, y for every env here)."""
    radius = float(check_value("radius", radius, error=RenderError))
    items = _rollouts(rollouts)
    if not items:
        raise RenderError("nothing to film: no rollouts given")
    p_size = spec.position_size
    qs, ps = [], []
    for r in items:
        if isinstance(r, dict):
            if "qpos" not in r:
                raise RenderError(f"records of {spec.name} hold no qpos to film")
            q = np.asarray(r["qpos"], np.float64)
            pos = np.asarray(r["pos"], np.float64) if "pos" in r else None
        else:
            q, pos = np.asarray(r, np.float64), None
        if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] != nq:
            raise RenderError(f"a rollout of {spec.name} must be qpos [T, {nq}], got shape "
                              f"{q.shape}")
        if not np.all(np.isfinite(q)):
            raise RenderError("a rollout holds non-finite qpos (NaN or inf)")
        pos = q[:, :p_size] if pos is None else pos.reshape(len(q), p_size)
        qs.append(q)
        ps.append(on_floor(pos))
    n = len(qs)

    def per_clip(v, what, depth):
        # None, one item for every rollout, or a list with one (or None) per rollout
        if v is None:
            return [None] * n
        if not (isinstance(v, (list, tuple)) and any(x is None for x in v)):
            try:
                arr = np.asarray(v, np.float64)
            except (ValueError, TypeError):  # ragged: a list of items
                arr = None
            if arr is not None and (arr.ndim == depth or (depth == 1 and arr.ndim == 0)):
                return [np.atleast_1d(arr)] * n
        got = as_items(v, depth)
        if len(got) != n:
            raise RenderError(f"{what}: {len(got)} given for {n} rollouts")
        return got

    out = []
    for q, pos, g, w in zip(qs, ps, per_clip(goals, "goals", 1),
                            per_clip(waypoints, "waypoints", 2), strict=True):
        if g is not None and w is not None:
            raise RenderError("a rollout takes a goal or waypoints, not both")
        tgt = None
        if g is not None:
            tgt = on_floor(check_goal(g, spec))
        elif w is not None:
            tgt = on_floor(check_points(w, "waypoint", spec))
        out.append(Clip(q, pos, tgt, radius))
    return out

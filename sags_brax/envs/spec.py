"""What SAGS needs from an env, declared once beside it: the ``TaskSpec``.

Every env in ``sags_brax.envs`` carries ``env.spec``. Planning, evaluation, figures,
composition, rendering and the CLI read it and nothing else: no module outside ``envs/``
indexes an observation to find a position or assumes an arena.

- ``features(state) -> [F]``: what the encoder ``L`` sees (the x, y prior of DADS by
  default: the body's position from the physics state; position plus velocity, or the
  whole observation, as options; ``feature_names`` label the entries).
- ``position(state) -> [P]``: the plane that goals, arrival and coverage are measured in
  (x, y of the torso; x alone for halfcheetah). ``position_names`` label it.
- The goal space: a goal is a point of that plane. ``goal_dims`` are the indices of the
  features that hold the position (``None``: the features do not contain it, so there is
  no zero-shot planning on them); ``zero_dims`` are features a target sets to zero (the
  velocity, so that the planner asks a momentum body to stop there).
  ``target_features(feat, goal)`` builds the target feature vector.
- ``bounds``: the arena box ``(lo, hi)`` of the position plane, or ``None`` (unbounded);
  ``reach``: a disc of this radius about the origin inside the box, where the plane is an
  arm's reach (reacher): goals must lie in it, coverage counts the cells that meet it.
- ``goal_origin``: where goals are drawn around (default the origin; a point feature's
  rest position, so that goals lie around where the point starts).
- ``feature_unit``: the position features are the position divided by this length, so
  that the encoder sees about the unit box whatever the body's size (reacher: its reach
  0.21); goals and bounds stay in metres.
- ``protocol``: the eval defaults that follow from the bounds and scale (goal
  distribution, arrival radius, planning budget, coverage cell size, rollout lengths).
- ``render``: what filming needs (the MuJoCo model, ``qpos`` of a state, cameras).
- ``up_cosine(qpos) -> [...]``: the cosine between the body's up axis and vertical at
  each record of a rollout's ``qpos`` (``None``: no body that can fall); ``upright``
  counts a step as standing within 60 degrees.
- ``rest_features``: the features of the body at rest, where a latent field is drawn
  with the position entries set per point (``None``: zeros; the arena's ``obs``: heading
  0, ``cos th = 1``).
- ``rest(state) -> action``: what the body is given while it stays at a goal
  (Algorithm 2's ``while not arrived``; ``None``: all zeros, no thrust or torque; an arm
  with momentum brakes instead).
- ``start_names``: what ``env.reset_at(rng, start)`` takes (x, y, heading for the arena
  bodies; the position for suite envs); a start of only the position entries is padded
  with zeros.

Beside the spec of a built env, each env name has an ``EnvInfo``: what the config and the
trainer need to know before the env is built (building an MJX env takes seconds): its
constructor, the features and backends it offers, its training defaults and measured
schedule, its stopping rule and the discrete agent's action table. ``sags_brax.envs``
keeps them in its registry: adding an env is one module and one registry entry.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax.errors import InputError


@dataclass(frozen=True)
class EvalProtocol:
    """How ``sags-brax eval`` measures skills on one env (defaults: Amoeba's arena).

    Goals: ``goals`` of them, uniform in the arena shrunk by ``goal_range`` (bounded
    envs, ``goal_distance = None``), or at a distance uniform in ``goal_distance`` =
    ``(lo, hi)`` from the start in a uniform direction (unbounded envs); a planner run of
    ``goal_steps`` steps at temperature ``plan_alpha``; arrival within ``radius``; after
    arrival (``on_arrival``) the planner goes on planning to the goal (``plan``, so
    ``goal_end`` asks the body to stay there under the planner) or, as Algorithm 2's
    ``while not arrived``, gives the env's rest action while the body is within the
    radius (``stop``). ``approach`` > 0 (bodies with momentum) rests on the way in too,
    whenever the last step moved more than ``approach`` times the distance left
    (``planning.follow_waypoints``), so that the body slows as it nears the goal.
    Coverage: ``coverage_skills`` random skills rolled out ``coverage_steps`` steps at
    ``coverage_alpha`` (0: deterministic), cells of side ``cell`` of the position plane.
    """

    goals: int = 50
    goal_range: float = 0.9
    goal_distance: tuple[float, float] | None = None
    goal_steps: int = 400
    radius: float = 0.05
    plan_alpha: float = 0.01
    rule: str = "direction"
    on_arrival: str = "plan"
    approach: float = 0.0
    coverage_skills: int = 64
    coverage_steps: int = 200
    coverage_alpha: float = 0.01
    cell: float = 0.1
    log_q_episodes: int = 64
    tours: int = 10
    tour_waypoints: int = 4
    tour_steps: int = 800

    def replace(self, **changes) -> EvalProtocol:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class RenderSpec:
    """What filming an env needs: ``model()`` builds its ``mujoco.MjModel``; ``qpos(state)``
    is the model's ``qpos`` for a state (jittable: rollouts record it); ``cameras`` the
    camera names offered, the first the default; ``track``: the camera follows the body
    (unbounded envs) instead of framing the arena; ``frame``: ``(x, y, z, distance)``, a
    free camera (``render.scene.TRACK_VIEWS``) fixed on that point from that far, for a
    model without cameras of its own (the reacher)."""

    model: Callable[[], Any]
    qpos: Callable[[Any], jax.Array]
    cameras: tuple[str, ...] = ("top",)
    track: bool = False
    frame: tuple[float, float, float, float] | None = None


UPRIGHT_COSINE = 0.5  # cos 60 degrees: ``TaskSpec.upright``'s bound


@dataclass(frozen=True, eq=False)
class TaskSpec:
    name: str
    feature: str
    feature_names: tuple[str, ...]
    features: Callable[[Any], jax.Array]
    position_names: tuple[str, ...]
    position: Callable[[Any], jax.Array]
    goal_dims: tuple[int, ...] | None
    zero_dims: tuple[int, ...] = ()
    bounds: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    reach: float | None = None
    goal_origin: tuple[float, ...] | None = None
    feature_unit: float = 1.0
    protocol: EvalProtocol = EvalProtocol()
    render: RenderSpec | None = None
    start_names: tuple[str, ...] = ("x", "y", "heading")
    rest: Callable[[Any], jax.Array] | None = None
    up_cosine: Callable[[np.ndarray], np.ndarray] | None = None
    rest_features: tuple[float, ...] | None = None
    top_speed: float | None = None  # the most the position moves in a step, where capped

    def field_base(self) -> jax.Array:
        """The features a latent field is drawn on, the position entries (``goal_dims``)
        then set per point: the body at rest (``rest_features``; default zeros)."""
        if self.rest_features is None:
            return jnp.zeros((self.feature_size,), jnp.float32)
        return jnp.asarray(self.rest_features, jnp.float32)

    def upright(self, qpos: np.ndarray) -> np.ndarray | None:
        """Whether the body stands at each record of ``qpos`` ``[..., nq]`` (the
        rollouts' ``qpos``): its up axis within 60 degrees of vertical (``up_cosine`` >=
        0.5); ``None`` where the env has no body that can fall (``up_cosine`` unset)."""
        if self.up_cosine is None:
            return None
        return np.asarray(self.up_cosine(np.asarray(qpos))) >= UPRIGHT_COSINE

    def rest_action(self, state, action: jax.Array) -> jax.Array:
        """The rest action in ``state``, shaped as ``action`` (``rest``, default zeros)."""
        if self.rest is None:
            return jnp.zeros_like(action)
        return self.rest(state).astype(action.dtype)

    @property
    def start_size(self) -> int:
        """Entries of a start given to ``env.reset_at`` (a pose, or a position)."""
        return len(self.start_names)

    # -- sizes --
    @property
    def feature_size(self) -> int:
        return len(self.feature_names)

    @property
    def position_size(self) -> int:
        return len(self.position_names)

    @property
    def can_plan(self) -> bool:
        """Whether goals can be planned to zero-shot (the features hold the position)."""
        return self.goal_dims is not None

    # -- the goal space --
    def target_features(self, feat: jax.Array, goal: jax.Array) -> jax.Array:
        """The target feature vector for ``goal`` (a point of the position plane) seen from
        the current features ``feat``: the position entries set to the goal, the
        ``zero_dims`` (velocities) set to 0, the rest kept."""
        if self.goal_dims is None:
            raise InputError(f"{self.name}: features {self.feature!r} do not hold the "
                             "position, so goals cannot be planned to; use a position feature")
        out = feat.at[..., jnp.asarray(self.goal_dims)].set(goal / self.feature_unit)
        if self.zero_dims:
            out = out.at[..., jnp.asarray(self.zero_dims)].set(0.0)
        return out

    def check_points(self, points, what: str = "goal") -> np.ndarray:
        """``[k, P]`` finite points of the position plane inside the bounds, else a one-line
        ``InputError`` naming the bad point and what is allowed."""
        p = self.position_size
        try:
            arr = np.asarray(points, np.float32)
        except (TypeError, ValueError):
            raise InputError(f"{what} must be points of {p} numbers "
                             f"({', '.join(self.position_names)}) for {self.name}, got "
                             f"{points!r}") from None
        if arr.ndim == 1:
            arr = arr[None]
        if arr.ndim != 2 or arr.shape[1] != p or arr.shape[0] < 1:
            raise InputError(f"{what} must be points of {p} numbers "
                             f"({', '.join(self.position_names)}) for {self.name}, got an "
                             f"array of shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{what} must be finite numbers, got {arr.tolist()}")
        if self.bounds is not None:
            lo, hi = (np.asarray(b, np.float32) for b in self.bounds)
            bad = np.any((arr < lo) | (arr > hi), axis=1)
            if bad.any():
                pt = _point(arr[np.argmax(bad)])
                box = ", ".join(f"{n} in [{a:g}, {b:g}]"
                                for n, a, b in zip(self.position_names, lo, hi, strict=True))
                raise InputError(f"{what} {pt} is outside the arena of {self.name}; allowed: "
                                 f"{box}")
        if self.reach is not None:
            far = np.linalg.norm(arr, axis=1) > self.reach + 1e-6
            if far.any():
                pt = _point(arr[np.argmax(far)])
                raise InputError(f"{what} {pt} is out of reach of {self.name}; allowed: "
                                 f"within {self.reach:g} of the origin")
        return arr

    def sample_goals(self, key: jax.Array, shape: tuple[int, ...], origin=None,
                     protocol: EvalProtocol | None = None) -> jax.Array:
        """Goals of ``shape + (P,)`` by ``protocol`` (default the spec's): uniform in the
        shrunk arena, or at a uniform distance in ``protocol.goal_distance`` from
        ``origin`` (default ``goal_origin``, else 0)."""
        p, proto = self.position_size, self.protocol if protocol is None else protocol
        if proto.goal_distance is None:
            if self.bounds is None:
                raise InputError(f"{self.name}: an unbounded env needs protocol.goal_distance")
            lo, hi = (jnp.asarray(b, jnp.float32) for b in self.bounds)
            mid, half = (lo + hi) / 2, (hi - lo) / 2 * proto.goal_range
            return jax.random.uniform(key, shape + (p,), minval=mid - half, maxval=mid + half)
        kd, kr = jax.random.split(key)
        d = jax.random.uniform(kd, shape + (1,), minval=proto.goal_distance[0],
                               maxval=proto.goal_distance[1])
        if p == 1:
            direction = jnp.where(jax.random.bernoulli(kr, 0.5, shape + (1,)), 1.0, -1.0)
        else:
            v = jax.random.normal(kr, shape + (p,))
            direction = v / jnp.linalg.norm(v, axis=-1, keepdims=True)
        if origin is None:
            origin = self.goal_origin or (0.0,) * p
        return jnp.asarray(origin, jnp.float32) + d * direction

    # -- coverage --
    def cells(self, positions) -> np.ndarray:
        """The distinct cells (integer coordinates, side ``protocol.cell``) that positions
        ``[..., P]`` visit, ``[k, P]``; in a bounded arena, clipped into its cells."""
        xy = np.asarray(positions)
        xy = xy.astype(xy.dtype if np.issubdtype(xy.dtype, np.floating) else np.float64)
        xy = xy.reshape(-1, self.position_size)
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        cell = self.protocol.cell
        if self.bounds is not None:
            lo, hi = (np.asarray(b, xy.dtype) for b in self.bounds)
            n = np.maximum(np.round((hi - lo) / cell).astype(int), 1)
            # (x - lo) / (hi - lo) * n: for Amoeba exactly the old (x + 1) / 2 * 20
            idx = np.clip(np.floor((xy - lo) / (hi - lo) * n.astype(xy.dtype)).astype(int),
                          0, n - 1)
            if self.reach is not None:  # only the cells that meet the disc
                idx = idx[self._meets_reach(idx)]
        else:
            idx = np.floor(xy / cell).astype(int)
        return np.unique(idx, axis=0) if len(idx) else idx

    def coverage(self, positions) -> dict:
        """``coverage_cells``: how many cells positions visit; ``coverage``: the fraction of
        the arena's cells (bounded envs) or the cell count as METRA reports it (unbounded)."""
        k = int(len(self.cells(positions)))
        if self.bounds is None:
            return {"coverage": float(k), "coverage_cells": k}
        return {"coverage": k / self.total_cells, "coverage_cells": k}

    @property
    def total_cells(self) -> int:
        """The cells of a bounded arena: all of its box, or those that meet the ``reach``
        disc."""
        lo, hi = (np.asarray(b, np.float64) for b in self.bounds)
        n = np.maximum(np.round((hi - lo) / self.protocol.cell), 1).astype(int)
        if self.reach is None:
            return int(np.prod(n))
        idx = np.stack(np.meshgrid(*(np.arange(m) for m in n), indexing="ij"), -1)
        return int(np.sum(self._meets_reach(idx.reshape(-1, len(n)))))

    def _meets_reach(self, idx: np.ndarray) -> np.ndarray:
        """Whether the cells ``idx`` ``[k, P]`` of the bounds' grid meet the ``reach`` disc
        (the cell's nearest point to the origin is within it)."""
        lo, hi = (np.asarray(b, np.float64) for b in self.bounds)
        side = (hi - lo) / np.maximum(np.round((hi - lo) / self.protocol.cell), 1)
        a, b = lo + idx * side, lo + (idx + 1) * side
        return np.linalg.norm(np.clip(0.0, a, b), axis=-1) <= self.reach

    # -- what the eval's numbers mean here --
    def metric_meanings(self, protocol: EvalProtocol | None = None) -> dict[str, str]:
        """One sentence per metric of ``sags_brax.evaluation`` that is about the env
        (coverage, displacement, goals, tours; not the method's ``log_q``), in this env's
        plane, units and ``protocol`` (default the spec's). Goals and tours are left out
        where the env cannot plan or the protocol has none."""
        p = self.protocol if protocol is None else protocol
        rollouts = (f"{p.coverage_skills} random skills rolled out {p.coverage_steps} steps "
                    f"from the start ({_acting(p.coverage_alpha)})")
        out = {"coverage": self._coverage_meaning(p, rollouts),
               "coverage_cells": f"the number of cells of side {p.cell:g} of the "
                                 f"{self._plane()} that {rollouts} visit",
               "displacement": "the mean distance from the start at the end of those "
                               "rollouts"}
        if self.up_cosine is not None:
            out["upright"] = ("the fraction of those rollouts' steps with the body's up axis "
                              "within 60 degrees of vertical")
        if not (self.can_plan and p.goals > 0):
            return out
        out["goal_hit"] = (f"the fraction of {p.goals} goals ({self._goals_meaning(p)}) "
                           f"that the closed-loop planner ({_acting(p.plan_alpha)}), started "
                           f"afresh for each, comes within {p.radius:g} of at any of "
                           f"{p.goal_steps} steps")
        out["goal_end"] = (f"the fraction of those goals it is within {p.radius:g} of at the "
                           f"last step; {_after_arrival(p)}")
        out["goal_dist"] = "the mean distance to the goal at the last step"
        out["goal_steps"] = (f"the mean steps to the first arrival (a miss counts "
                             f"{p.goal_steps})")
        if p.tours > 0:
            out["waypoint_done"] = (f"the fraction of {p.tours} tours of {p.tour_waypoints} "
                                    "random waypoints (drawn as the goals) that the planner "
                                    f"completes in order within {p.tour_steps} steps")
        return out

    def _coverage_meaning(self, p: EvalProtocol, rollouts: str) -> str:
        if self.bounds is None:
            return (f"the number of cells of side {p.cell:g} that {rollouts} visit "
                    "(unbounded plane: a count, METRA's measure)")
        if self.reach is not None:
            return (f"the fraction of the {self.total_cells} cells of side {p.cell:g} that "
                    f"meet the disc of reach (radius {self.reach:g} about the root) visited "
                    f"by {rollouts}")
        return (f"the fraction of the {self.total_cells} cells of side {p.cell:g} of the "
                f"arena {self._box(1.0)} that {rollouts} visit")

    def _goals_meaning(self, p: EvalProtocol) -> str:
        if p.goal_distance is None:
            return f"drawn uniformly in {self._box(p.goal_range)}"
        lo, hi = p.goal_distance
        origin = "the origin" if self.goal_origin is None else \
            f"({', '.join(f'{v:g}' for v in self.goal_origin)})"
        way = "ahead or behind" if self.position_size == 1 else "in a uniform direction"
        within = f", inside the reach of {self.reach:g}" if self.reach is not None else ""
        return f"at a distance uniform in [{lo:g}, {hi:g}] from {origin}, {way}{within}"

    def _plane(self) -> str:
        names = self.position_names
        return f"{names[0]} axis" if len(names) == 1 else f"({', '.join(names)}) plane"

    def _box(self, shrink: float) -> str:
        """The arena, shrunk about its middle by ``shrink``, as ``x in [a, b], y in [c, d]``."""
        lo, hi = (np.asarray(b, np.float64) for b in self.bounds)
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * shrink
        return ", ".join(f"{n} in [{m - h:g}, {m + h:g}]" for n, m, h in
                         zip(self.position_names, mid, half, strict=True))


def _acting(alpha: float) -> str:
    return "deterministic" if alpha == 0 else f"acting at temperature {alpha:g}"


def _after_arrival(p: EvalProtocol) -> str:
    if p.on_arrival == "stop":
        text = ("after arriving the body gets the env's rest action while within the "
                "radius (Algorithm 2's while-not-arrived)")
    else:
        text = "after arriving the planner goes on planning to the goal, so it must stay"
    if p.approach > 0:
        text += (f"; it also rests on the way in whenever its last step was more than "
                 f"{p.approach:g} times the distance left")
    return text


def _point(p: np.ndarray) -> str:
    """A point as a message shows it: ``[0.2, 0.1]``, not float32's 17 digits."""
    return str([round(float(v), 6) for v in p])


Rule = Mapping[str, tuple[str, float]]


@dataclass(frozen=True)
class StoppingRule:
    """Stopping a run when it is done (``Config.stop_every``; ``sags_brax.stopping``).

    Every ``stop_every`` iterations from ``first_check`` on, the agent is evaluated on
    validation goals (eval seed ``config.seed + VALIDATION_OFFSET``) and the run stops
    once ``rule`` holds: the env's quality ``bar`` (what a run should meet on anyone's
    goals) with a margin, since 50 goals and 64 skills are a noisy sample. Each entry is
    ``metric: (">=" or "<=", value)``."""

    bar: Rule
    rule: Rule
    first_check: int = 0


def _no_schedule(skills: int, method: str) -> dict:
    return {}


@dataclass(frozen=True, eq=False)
class EnvInfo:
    """What the package knows of env ``name`` before building it (the registry's entry).

    - ``make(**options) -> Env``: builds it (``features=``, ``random_start=`` and, for the
      suite, ``backend=``, ``terminate=``, ``observe_position=``);
    - ``features``: the encoder features it offers, the first its default;
    - ``backends``: the physics backends it runs on, the first its default;
    - ``train_defaults``: the config fields ``Config.for_env`` sets for it;
    - ``method_defaults``: by method name, the fields ``Config.for_env`` sets over those
      for that method only (a value measured for one method's reward);
    - ``schedule(skills, method) -> dict``: what unset ``iterations``, ``q_updates`` and
      ``stop_every`` resolve to where they were measured for this env (else ``Config``'s
      fallbacks);
    - ``stopping``: its ``StoppingRule`` (``None``: no stopping when done);
    - ``action_table``: ``[K, action_size]`` actions of the discrete soft-Q agent
      (``None``: continuous agents only);
    - ``suite``: one of Brax's own envs (``sags_brax.envs.suite``);
    - ``position_option``: its observation can include the torso's position, which it
      leaves out by default (``make(observe_position=True)``);
    - ``healthy_range``: Brax's model has a healthy range of the torso's height
      (``healthy_z_range``: the rule of its early termination);
    - ``presets``: named sets of config fields for other hardware, by name (``gpu``: sized
      for one GPU), applied over ``train_defaults`` by ``Config.for_env(env, preset=)``;
    - ``check_point(feature)``: raises a one-line ``InputError`` unless ``feature`` is a
      point feature of the env's model (``sags_brax.envs.bodies``; ``None``: it has none);
    - ``protocol``: its ``EvalProtocol`` (the built env's ``spec.protocol``).
    """

    name: str
    make: Callable[..., Any]
    features: tuple[str, ...]
    backends: tuple[str, ...]
    train_defaults: Mapping[str, Any] = dataclasses.field(
        default_factory=lambda: MappingProxyType({}))
    method_defaults: Mapping[str, Mapping[str, Any]] = dataclasses.field(
        default_factory=lambda: MappingProxyType({}))
    schedule: Callable[[int, str], dict] = _no_schedule
    stopping: StoppingRule | None = None
    action_table: np.ndarray | None = None
    suite: bool = False
    position_option: bool = False
    healthy_range: bool = False
    check_point: Callable[[str], None] | None = None
    presets: Mapping[str, Mapping[str, Any]] = dataclasses.field(
        default_factory=lambda: MappingProxyType({}))
    protocol: EvalProtocol = EvalProtocol()

    def check_feature(self, feature: str) -> None:
        """A one-line ``InputError`` unless ``feature`` is one the env offers: a name of
        ``features`` or a point feature of its model."""
        if feature in self.features:
            return
        if self.check_point is None:
            raise feature_error(self.name, feature, self.features)
        if "." in feature:
            self.check_point(feature)  # names the bad body or axes
            return
        try:
            self.check_point(feature)
        except InputError:
            raise feature_error(self.name, feature,
                                (*self.features, "<body>[.axes]")) from None


def feature_error(env: str, name, allowed) -> InputError:
    return InputError(f"unknown features {name!r} for {env}; allowed: {', '.join(allowed)}")

"""Solid ground for Brax's ant and humanoid: floor contacts for the torso and the limbs.

Why: Brax's ``ant.xml`` and ``humanoid.xml`` give floor contact to the feet only (every
other geom has contype 0 / conaffinity 0), so with early termination off, as the suite
runs them (``sags_brax.envs.suite``), a body that falls over sinks through the floor and
travels under it: a random policy's ant has its torso below the floor at 47% of its steps,
the humanoid at 66% (the numbers below).

What: ``solid_ground(env, name, limbs=True)`` rebuilds the env's Brax ``System`` from
Brax's own asset XML with the chosen geoms (``FLOOR_GEOMS``) at contype 1 (the floor's
conaffinity bit) and conaffinity 0, as Brax's feet are: they collide with the floor
(contype 0, conaffinity 1) and nothing else, not with each other (no self-collisions: no
body geom has conaffinity). From that rebuilt ``System`` it takes only the fields the edit
changes (``geom_contype``, ``body_contype``, the MuJoCo model and its BVH sizes
``_sizes``) and keeps everything else of the env's, its own settings included (MJX:
Newton, ``opt.iterations`` 1, ``opt.ls_iterations`` 4, no Euler damping; spring and
positional: their timestep and gears): tests/test_ground.py compares every field. It
works on all four backends, which all find contacts with ``mjx.collision`` from these
fields: an ant dropped upside down (8 rollouts, random actions, 150 steps) has its torso
below the floor at 93/96/30% of its steps on spring/positional/generalized without the
fix, 0% with it (lowest torso z 0.24/0.25/0.24); the humanoid 87/87/87% -> 0%.

Which geoms: against a plane a capsule touches at one of its two end caps (the lowest
point of a segment is an end), so a capsule whose caps other colliding geoms cover adds
nothing but cost (MJX: one contact per sphere, two per capsule, each 4 rows of the
constraint solver at condim 3), and is left out.

- ant, torso: ``torso_geom`` (the sphere, r 0.25; 1 contact). limbs: the four thighs
  (``*_leg_geom``, hip to knee; 8 contacts). That is the whole body, exactly: the hip
  capsules (``aux_*``, torso centre to hip) end inside the torso sphere and at the
  thigh's hip cap; the shins (``*_ankle_geom``) at the thigh's knee cap and the foot
  sphere, both of the same radius 0.08.
- humanoid, torso: the chest (``torso1``), ``head`` and pelvis (``butt``) (5 contacts);
  the two waist capsules between chest and pelvis stay within a few cm of them (below).
  limbs: the shins (knee and ankle caps; the thigh's caps are the hip, inside the
  pelvis's, and the knee, beside the shin's), the upper arms (shoulder, elbow) and the
  hands (the forearm's caps: beside the elbow, inside the hand) (10 contacts). The full
  set (waists, thighs, forearms too: 27 contacts) cut the steps/s by 51% (once measured)
  for 0.9% instead of 3.6% of steps with a geom over 2 cm under the floor (none over 5
  cm with either).
- halfcheetah is left as Brax has it: its head, thighs and feet collide, and in 48
  random-action rollouts (spring, its default) its torso capsule never went more than
  2.1 cm under the floor; the shins, which do not collide, went more than 2 cm under at
  0.8 and 2.2% of the steps (11 and 9.5 cm at most), no deeper than its colliding feet
  (up to 14 cm: spring's soft contacts).

Cost (MJX, env steps/s of ``jit(scan(vmap(SuiteEnv.step)))``, 64 envs, 100 steps of
random actions, after the compile, median of 3, the three variants timed interleaved in
one process on the shared 2-core CPU; two or three runs each, /tmp scripts):

    ant       Brax 15.2-16.6k  torso 14.7-15.8k (-2 to -6%)   +limbs 10.8-12.0k (-27 to -29%)
    humanoid  Brax  6.3-8.7k   torso  4.9-6.9k (-15 to -24%)  +limbs  3.6-5.5k (-34 to -43%)

(ranges over the runs, the percentages within each run). A cold compile of that program
took longer too, once measured: ant 28 s, 30 s with the torso, 41 s with the limbs.

Effect (MJX, ``sags_brax.make(name)``, random_start on; 48 ant / 32 humanoid rollouts of
200 steps of uniform random actions from ``jax.random.PRNGKey(1000)``; torso z is
``q[2]``; cells: distinct 1 x 1 cells of the torso's (x, y) over all rollouts and steps;
"geom under": any body geom's lowest point more than 2 cm under the floor):

    ant       rollouts below  steps below  final z  cells  geom under
    Brax          100%           47%       -0.05     69       60%
    torso           0%            0%        0.30     71       41%
    +limbs          0%            0%        0.28     59      1.7%
    humanoid
    Brax          100%           66%       -0.93      7       85%
    torso           0%            0%        0.11      5       85%
    +limbs          0%            0%        0.11      4      3.6%

Soft contacts still let a geom press in: with the limbs, the deepest point of any geom
over these rollouts was 8 cm (an ant's foot, which Brax's model already collides) and
4.2 cm (the humanoid's upper waist); the torso sphere 4 cm at impact.

Apply it before anything reads ``env.sys`` into a compiled program: jitted functions
keep the ``sys`` they were traced with.
"""

from __future__ import annotations

import dataclasses
import warnings
from xml.etree import ElementTree

import mujoco
import numpy as np
from brax.io import mjcf

from sags_brax.envs.bodies import asset_path
from sags_brax.errors import InputError

# Per env: the geoms given floor contact (in Brax's asset file): the torso's, and with
# ``limbs=True`` the limbs' too (why these: the module docstring).
FLOOR_GEOMS = {
    "ant": {
        "torso": ("torso_geom",),
        "limbs": ("left_leg_geom", "right_leg_geom", "back_leg_geom", "rightback_leg_geom"),
    },
    "humanoid": {
        "torso": ("torso1", "head", "butt"),
        "limbs": ("right_shin1", "left_shin1", "right_uarm1", "right_hand",
                  "left_uarm1", "left_hand"),
    },
}


def floor_geoms(name: str, limbs: bool = True) -> tuple[str, ...]:
    """The names of the geoms ``solid_ground`` gives floor contact in env ``name``."""
    if name not in FLOOR_GEOMS:
        raise InputError(f"solid ground is defined for {', '.join(sorted(FLOOR_GEOMS))}, "
                         f"not {name!r}")
    parts = FLOOR_GEOMS[name]
    return parts["torso"] + (parts["limbs"] if limbs else ())


def solid_ground(env, name: str, limbs: bool = True) -> None:
    """Give the Brax env ``env`` floor contacts for the torso, and with ``limbs`` for the
    limbs too: replaces ``env.sys`` (the old one is left as it was).

    Args:
      env: the Brax ``PipelineEnv`` of ``name`` (what ``brax.envs.get_environment(name,
        backend=...)`` returns; ``SuiteEnv`` keeps it as ``_env``), on any backend.
      name: ``ant`` or ``humanoid`` (``FLOOR_GEOMS``); anything else raises
        ``InputError``, as does a model without those geoms.
      limbs: also the legs (and the humanoid's arms). They cost 27-29% (ant) or 34-43%
        (humanoid) of the MJX steps/s against Brax's model, the torso alone 2-6% or
        15-24%; without them the limbs still pass through the floor.

    Calling it again adds to what an earlier call gave (torso, then limbs)."""
    geoms = floor_geoms(name, limbs)
    path = asset_path(name)
    cur = env.sys.mj_model
    floor = _floor_bit(cur)
    bits = {}  # the contacts the env has now (Brax's, or an earlier call's), by geom
    for g in range(cur.ngeom):
        gname = mujoco.mj_id2name(cur, mujoco.mjtObj.mjOBJ_GEOM, g)
        if gname:
            bits[gname] = (int(cur.geom_contype[g]), int(cur.geom_conaffinity[g]))
    missing = [g for g in geoms if g not in bits]
    if missing:
        raise InputError(f"env {name!r} has no geom {missing[0]!r}")
    xml = path.read_text()
    with warnings.catch_warnings():  # Brax's "System is not maintained" notice
        warnings.simplefilter("ignore", UserWarning)
        old = mjcf.loads(_with_bits(xml, bits))
        new = mjcf.loads(_with_bits(xml, {**bits, **{g: (floor, 0) for g in geoms}}))
    if not all(_same(getattr(old, f), getattr(env.sys, f))
               for f in ("geom_type", "geom_size", "geom_bodyid", "body_parentid")):
        raise InputError(f"env's model is not Brax's {path.name}")
    env.sys = _merge(env.sys, old, new, "sys")


def _with_bits(xml: str, bits: dict) -> str:
    """The model ``xml`` with each named geom's (contype, conaffinity) from ``bits``."""
    elem = ElementTree.fromstring(xml)
    for g in elem.iter("geom"):
        if g.get("name") in bits:
            contype, conaffinity = bits[g.get("name")]
            g.set("contype", str(contype))
            g.set("conaffinity", str(conaffinity))
    return ElementTree.tostring(elem, encoding="unicode")


def _floor_bit(mj: mujoco.MjModel) -> int:
    """The contype that collides with the floor (the world body's plane) only."""
    planes = [g for g in range(mj.ngeom)
              if mj.geom_bodyid[g] == 0 and mj.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    if len(planes) != 1:
        raise InputError(f"expected one floor plane, found {len(planes)}")
    bit = int(mj.geom_conaffinity[planes[0]])
    others = np.flatnonzero(mj.geom_conaffinity & bit).tolist()
    if not bit or others != planes:  # a contype of `bit` would meet more than the floor
        raise InputError(f"the floor's conaffinity {bit} is shared by geoms {others}")
    return bit


def _same(a, b) -> bool:
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if a is None or b is None or isinstance(a, (str, bool)) or isinstance(b, (str, bool)):
        return a == b
    a, b = np.asarray(a), np.asarray(b)
    nan = a.dtype.kind in "fc" and b.dtype.kind in "fc"
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=nan)


def _merge(cur, old, new, where: str):
    """``cur`` with each field where ``new`` differs from ``old`` taken from ``new``; a
    field ``cur`` changed itself (the env's own settings) is kept."""
    changes = {}
    for f in dataclasses.fields(cur):
        c, o, n = getattr(cur, f.name), getattr(old, f.name), getattr(new, f.name)
        if f.name == "mj_model":
            changes[f.name] = n
        elif dataclasses.is_dataclass(c):
            m = _merge(c, o, n, f"{where}.{f.name}")
            if m is not c:
                changes[f.name] = m
        elif not _same(o, n):
            if not _same(c, o):
                raise InputError(f"the env changed {where}.{f.name}, which the floor "
                                 "contacts change too")
            changes[f.name] = n
    return cur.replace(**changes) if changes else cur

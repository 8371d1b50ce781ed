"""Features from any body of a Brax model, or a point fixed on one, by name.

A point feature is written ``"<body>"`` or ``"<body>.<axes>"``: the world position of the
MuJoCo body called ``<body>`` in the env's model, on the axes ``<axes>`` (``x``, ``y``,
``z`` or any of them in that order: ``xy``, ``xyz``, ``yz``, ...; default ``xy``, ``x``
for the 1-D suite envs), read from the physics state's link transforms
(``pipeline_state.x``, which every Brax backend fills). Examples: ``torso.xy`` (the ant),
``fingertip`` (reacher's, 0.11 along its second link, as Brax's reacher observation
computes it), ``tips_arm.xyz`` and ``object.xy`` (pusher).

MuJoCo fuses a body without joints into its parent (reacher's ``fingertip``, pusher's
``tips_arm``), so such a body is not one of Brax's links: it is a point fixed on its
nearest ancestor that is one, at the sum of the ``pos`` offsets between them in the
model's XML (``BodyPoint``). Names are checked against the XML's bodies: an unknown
one, or axes other than x, y, z, is one ``InputError`` line naming what is allowed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import brax
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax import math

from sags_brax.errors import InputError

AXES = "xyz"
# Brax's ``math.rotate`` (one vector by one quaternion) over any batch of quaternions.
_rotate = jnp.vectorize(math.rotate, signature="(3),(4)->(3)")
# Brax's asset file of each env whose file is not named after it.
ASSETS = {"halfcheetah": "half_cheetah.xml"}


def asset_path(env: str) -> Path:
    """Brax's MJCF file of suite env ``env`` (it may not exist for envs of other models)."""
    return Path(brax.__file__).parent / "envs" / "assets" / ASSETS.get(env, f"{env}.xml")


@functools.lru_cache(maxsize=None)
def body_tree(env: str) -> dict[str, tuple[str | None, tuple[float, float, float], bool]]:
    """The bodies of ``env``'s XML by name: ``(parent name, pos in the parent's frame,
    whether it has a rotation of its own)``; empty where Brax has no asset file for it."""
    path = asset_path(env)
    if not path.exists():
        return {}
    root = ElementTree.parse(path).getroot()
    out: dict = {}

    def walk(elem, parent):
        for b in elem.findall("body"):
            name = b.get("name")
            pos = tuple(float(v) for v in (b.get("pos") or "0 0 0").split())
            turned = any(b.get(k) is not None for k in ("quat", "euler", "axisangle",
                                                        "xyaxes", "zaxis"))
            if name:
                out[name] = (parent, pos, turned)
            walk(b, name)

    walk(root.find("worldbody"), None)
    return out


def body_names(env: str) -> tuple[str, ...]:
    return tuple(body_tree(env))


def parse(env: str, feature: str, default_axes: str = "xy") -> tuple[str, str]:
    """``(body, axes)`` of a point feature of ``env``; a one-line ``InputError`` if the
    body is not in the model or the axes are not some of x, y, z in order."""
    body, _, axes = feature.partition(".")
    axes = axes or default_axes
    names = body_names(env)
    if body not in names:
        raise InputError(f"unknown body {body!r} for {env}; allowed: {', '.join(names)}")
    if not axes or any(a not in AXES for a in axes) or sorted(set(axes), key=AXES.index) \
            != list(axes):
        raise InputError(f"bad axes {axes!r} in feature {feature!r}; allowed: some of x, y, "
                         "z in that order (x, xy, xyz, yz, ...)")
    return body, axes


@dataclass(frozen=True)
class BodyPoint:
    """The point ``offset`` (in the link's frame) of Brax link ``link`` (its index in
    ``sys.link_names``), on ``axes`` (indices into x, y, z)."""

    link: int
    offset: tuple[float, float, float]
    axes: tuple[int, ...]

    def __call__(self, pipeline_state) -> jax.Array:
        """The point's world position on ``axes``, ``[..., len(axes)]`` (any batch shape)."""
        x = pipeline_state.x
        pos = x.pos[..., self.link, :]
        if any(self.offset):
            pos = pos + _rotate(jnp.asarray(self.offset, pos.dtype), x.rot[..., self.link, :])
        return pos[..., jnp.asarray(self.axes)]


def rest_position(mj_model, point: BodyPoint) -> tuple[float, ...]:
    """Where ``point`` is with the model at its ``qpos0`` (MuJoCo on the host)."""
    data = mujoco.MjData(mj_model)
    mujoco.mj_forward(mj_model, data)
    link = point.link + 1  # Brax's links are MuJoCo's bodies but the world
    rot = np.asarray(data.xmat[link]).reshape(3, 3)
    pos = np.asarray(data.xpos[link]) + rot @ np.asarray(point.offset)
    return tuple(float(pos[a]) for a in point.axes)


def body_point(env: str, feature: str, link_names, default_axes: str = "xy") -> BodyPoint:
    """The ``BodyPoint`` a point feature of ``env`` reads, for a model whose Brax links are
    ``link_names``: the body itself, or the nearest ancestor link with the offsets summed."""
    body, axes = parse(env, feature, default_axes)
    tree, links = body_tree(env), list(link_names)
    offset, name = np.zeros(3), body
    while name not in links:
        parent, pos, turned = tree[name]
        if turned or parent is None:
            raise InputError(f"body {body!r} of {env} is not fixed on a link by offsets "
                             "alone; use one of its links: " + ", ".join(links))
        offset, name = offset + np.asarray(pos), parent
    return BodyPoint(links.index(name), tuple(float(v) for v in offset),
                     tuple(AXES.index(a) for a in axes))

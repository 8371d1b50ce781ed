"""The [-1, 1]^2 arena that Amoeba and the planar body share: its bounds and eval
protocol, the spec of a body on it, start poses, the discrete (move, turn) action table,
and the planar body's MuJoCo model (Amoeba is filmed through it)."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from sags_brax.envs.spec import EvalProtocol, RenderSpec, TaskSpec, feature_error

ARENA = 1.0
ASSETS = Path(__file__).resolve().parents[2] / "assets"
MODEL_PATH = ASSETS / "planar_body.xml"
BOUNDS = ((-ARENA, -ARENA), (ARENA, ARENA))
# The eval protocol (docs/amoeba.md, "The env and its eval"): 50 goals in [-0.9, 0.9]^2,
# radius 0.05, 400 steps; coverage of the 20 x 20 cells of the arena by 64 random skills'
# 200-step rollouts.
ARENA_PROTOCOL = EvalProtocol()
TOP_SPEED = 0.02  # both bodies' top speed per step (Amoeba's move; planar's full thrust)


def arena_spec(name: str, feature: str, obs_features, pose_fn, velocity_fn=None,
               render: RenderSpec | None = None) -> TaskSpec:
    """The spec of a body on the [-1, 1]^2 arena (Amoeba, the planar body). Features:
    ``xy`` (position), ``obs`` (the whole observation ``[x, y, cos th, sin th]``) and, with
    ``velocity_fn``, ``xy_vel`` (position and velocity; a goal asks for zero velocity)."""
    kinds = ("xy", "obs") + (("xy_vel",) if velocity_fn is not None else ())
    pos = lambda s: pose_fn(s)[..., :2]
    rest = None
    if feature == "xy":
        feats, names, zero = pos, ("x", "y"), ()
    elif feature == "obs":
        feats, names, zero = obs_features, ("x", "y", "cos th", "sin th"), ()
        rest = (0.0, 0.0, 1.0, 0.0)  # heading 0
    elif feature == "xy_vel" and velocity_fn is not None:
        feats = lambda s: jnp.concatenate([pos(s), velocity_fn(s)], axis=-1)
        names, zero = ("x", "y", "vx", "vy"), (2, 3)
    else:
        raise feature_error(name, feature, kinds)
    return TaskSpec(name=name, feature=feature, feature_names=names, features=feats,
                    position_names=("x", "y"), position=pos, goal_dims=(0, 1),
                    zero_dims=zero, bounds=BOUNDS, protocol=ARENA_PROTOCOL, render=render,
                    rest_features=rest, top_speed=TOP_SPEED)


# (move, turn) for each of the 9 discrete actions: the fixed 3 x 3 table {-1, 0, 1}^2.
ACTION_TABLE = np.array([[m, t] for m in (-1.0, 0.0, 1.0) for t in (-1.0, 0.0, 1.0)], np.float32)


def start_pose(rng: jax.Array, random_start: bool) -> jax.Array:
    """The pose an episode starts from: the origin with heading 0, or (``random_start``)
    a uniform position in the arena with a uniform heading."""
    if not random_start:
        return jnp.zeros(3)
    k1, k2 = jax.random.split(rng)
    xy = jax.random.uniform(k1, (2,), minval=-ARENA, maxval=ARENA)
    th = jax.random.uniform(k2, (1,), minval=-jnp.pi, maxval=jnp.pi)
    return jnp.concatenate([xy, th])


def pose_to_obs(pose: jax.Array) -> jax.Array:
    """``[x, y, th] -> [x, y, cos th, sin th]``."""
    th = pose[..., 2]
    return jnp.stack([pose[..., 0], pose[..., 1], jnp.cos(th), jnp.sin(th)], axis=-1)


def model_path() -> Path:
    """Where ``planar_body.xml`` lives; a clear error if the checkout lacks it."""
    if not MODEL_PATH.is_file():
        raise FileNotFoundError(
            f"the planar body's model {str(MODEL_PATH)!r} is missing: sags_brax looks for "
            "the repository's assets/ folder beside the package (install it editable, "
            "`pip install -e .`)")
    return MODEL_PATH


def load_mj_model() -> mujoco.MjModel:
    """The planar body as a host-side ``mujoco.MjModel`` (the renderer films it)."""
    return mujoco.MjModel.from_xml_path(str(model_path()))

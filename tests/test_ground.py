"""``sags_brax.envs.ground.solid_ground``: floor contacts for the ant's and humanoid's
torso and limbs (Brax's models give them to the feet only).

Cheap checks first: what the fix changes in Brax's ``System`` (nothing but the contact
bits, on every backend), and in MuJoCo's own physics (``sys.mj_model``, stepped on the
CPU: no compile) that a body dropped upside down stays on the floor with the fix and
sinks through it without. Then the same drop through the env's MJX pipeline: one program
per model, with the fix and without (the ant's two take 28 to 38 s together on 2 cores,
the humanoid's 60 to 80 s, so that one is marked slow; the rest of the file, 2 s).
"""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from brax import envs as brax_envs

import sags_brax
from sags_brax.envs.ground import FLOOR_GEOMS, floor_geoms, solid_ground
from sags_brax.envs.suite import facts
from sags_brax.errors import InputError

UPSIDE_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # half a turn about x: (w, x, y, z)
# Drop heights and floor margins for the torso's origin (``q[2]``): the ant's torso is a
# sphere of radius 0.25, the humanoid's torso origin is on the axis of its chest capsule
# (radius 0.07); MuJoCo's soft contacts let a body sink a few mm at rest and up to 4 cm in
# impacts (random-action rollouts: module docstring of ``sags_brax.envs.ground``), so the
# torso stays above radius - 5 cm (ant), radius - 3 cm (humanoid) once it lies on the
# floor, where without the fix it falls through (below 0).
DROP = {"ant": (0.4, 0.25 - 0.05), "humanoid": (0.45, 0.07 - 0.03)}
STEPS = 150  # control steps: 7.5 s for the ant, 2.25 s for the humanoid


def _fields(sys) -> dict:
    """Every leaf of a Brax ``System`` by its path (the MuJoCo model by identity)."""
    out = {}

    def walk(obj, path):
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            for f in dataclasses.fields(obj):
                walk(getattr(obj, f.name), f"{path}.{f.name}")
        else:
            out[path] = obj

    walk(sys, "")
    return out


def _same(a, b) -> bool:
    if isinstance(a, mujoco.MjModel) or isinstance(b, mujoco.MjModel):
        return a is b
    a, b = np.asarray(a), np.asarray(b)
    nan = a.dtype.kind in "fc" and b.dtype.kind in "fc"
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=nan)


def _brax_env(name, backend=None):
    """Brax's own env, as the suite builds it (no termination, no reset noise) but
    without the fix the suite applies."""
    return brax_envs.get_environment(name, backend=backend or facts(name).backend,
                                     terminate_when_unhealthy=False, reset_noise_scale=0.0)


@pytest.mark.parametrize("name", sorted(FLOOR_GEOMS))
def test_the_suite_stands_on_solid_ground_by_default(name):
    """``sags_brax.make`` gives the body's torso and limbs floor contact; Brax's has the
    feet alone."""
    mj = sags_brax.make(name)._env.sys.mj_model
    ids = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, g) for g in floor_geoms(name)]
    assert np.all(mj.geom_contype[ids] == 1)
    assert np.all(_brax_env(name).sys.mj_model.geom_contype[ids] == 0)


@pytest.mark.parametrize("name,backend", [
    ("ant", "mjx"), ("ant", "spring"), ("ant", "positional"), ("ant", "generalized"),
    ("humanoid", "mjx"), ("humanoid", "spring")])
def test_only_the_contact_bits_change(name, backend):
    """The new ``sys`` is Brax's, solver settings and all (``opt.iterations``, the
    backend's timestep and gears), but for the chosen geoms' contype (conaffinity stays
    0), their bodies' (MuJoCo's broad phase), the MuJoCo model recompiled with them and
    its sizes (``nbvh``: MuJoCo's bounding volumes of the colliding geoms); the floor
    gets one more contact per sphere and two per capsule; the old ``sys`` is left alone."""
    env = _brax_env(name, backend)
    old = env.sys
    before = _fields(old)
    solid_ground(env, name)
    after = _fields(env.sys)
    assert set(before) == set(after)
    changed = {k for k in before if not _same(before[k], after[k])}
    assert changed == {".geom_contype", ".body_contype", ".mj_model", "._sizes"}
    mj = env.sys.mj_model
    ids = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, g) for g in floor_geoms(name)]
    assert np.all(env.sys.geom_contype[ids] == 1) and np.all(env.sys.geom_conaffinity[ids] == 0)
    np.testing.assert_array_equal(mj.geom_contype, env.sys.geom_contype)
    np.testing.assert_array_equal(mj.geom_conaffinity, env.sys.geom_conaffinity)
    # the floor is the only geom with conaffinity: the new contacts are with it alone
    assert np.flatnonzero(env.sys.geom_conaffinity).tolist() == [0]
    assert old.mj_model.geom_contype[ids].sum() == 0  # Brax's model untouched
    caps = sum(mj.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE for i in ids)
    from mujoco import mjx

    ncon = lambda s: mjx.make_data(s).ncon
    assert ncon(env.sys) == ncon(old) + len(ids) + caps  # sphere: 1, capsule: 2


def test_torso_only_and_bad_names():
    env = _brax_env("ant")
    solid_ground(env, "ant", limbs=False)
    assert floor_geoms("ant", limbs=False) == FLOOR_GEOMS["ant"]["torso"] == ("torso_geom",)
    on = np.flatnonzero(env.sys.geom_contype).tolist()
    assert len(on) == 4 + 1  # the four feet and the torso
    solid_ground(env, "ant")  # again, with the limbs: adds them
    assert len(np.flatnonzero(env.sys.geom_contype)) == 4 + 1 + 4
    with pytest.raises(InputError, match="not 'walker2d'"):
        solid_ground(env, "walker2d")
    with pytest.raises(InputError, match="has no geom 'torso1'"):
        solid_ground(env, "humanoid")  # the ant has no humanoid parts


def _drop_mujoco(mj: mujoco.MjModel, init_q, name: str, steps: int):
    """A body dropped upside down at rest, stepped by MuJoCo (CPU): the torso's height at
    each step and the final ``MjData``."""
    d = mujoco.MjData(mj)
    d.qpos[:] = init_q
    d.qpos[2], d.qpos[3:7] = DROP[name][0], UPSIDE_DOWN
    z = []
    for _ in range(steps):
        mujoco.mj_step(mj, d)
        z.append(d.qpos[2])
    return np.array(z), d


@pytest.mark.parametrize("name", ["ant", "humanoid"])
@pytest.mark.parametrize("limbs", [False, True])
def test_upside_down_body_stays_on_the_floor_in_mujoco(name, limbs):
    env = _brax_env(name)
    mj0, init_q = env.sys.mj_model, np.asarray(env.sys.init_q)
    solid_ground(env, name, limbs=limbs)
    steps = int(round(3.0 / mj0.opt.timestep))  # 3 s
    margin = DROP[name][1]
    fixed, d = _drop_mujoco(env.sys.mj_model, init_q, name, steps)
    assert fixed.min() > margin, fixed.min()
    if limbs:  # and no geom of the body then lies more than 3 cm under the floor
        assert np.all(_lowest(env.sys.mj_model, d)[1:] > -0.03)
    brax_own, _ = _drop_mujoco(mj0, init_q, name, steps)
    assert brax_own.min() < 0.0  # so the check can fail: without the fix it falls through


def _lowest(mj, d) -> np.ndarray:
    """The lowest point of each sphere or capsule geom (the floor's is meaningless)."""
    up = np.abs(d.geom_xmat.reshape(-1, 3, 3)[:, 2, 2])
    half = np.where(mj.geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE, mj.geom_size[:, 1], 0.0)
    return d.geom_xpos[:, 2] - half * up - mj.geom_size[:, 0]


def _drop_mjx(name: str, fix: bool) -> np.ndarray:
    """The torso height of the env dropped upside down, through ``SuiteEnv.step`` with
    random actions: one compiled program (reset, flip, pipeline_init, scan of steps)."""
    env = sags_brax.make(name, random_start=False)  # the fix applied
    if not fix:
        env._env = _brax_env(name, "mjx")
    height = DROP[name][0]

    @jax.jit
    def run(key):
        state = env.reset(key)
        ps = state.pipeline_state
        q = ps.q.at[2].set(height).at[3:7].set(jnp.asarray(UPSIDE_DOWN, ps.q.dtype))
        state = state.replace(pipeline_state=env._env.pipeline_init(q, jnp.zeros_like(ps.qd)))

        def body(s, k):
            s = env.step(s, jax.random.uniform(k, (env.action_size,), minval=-1.0, maxval=1.0))
            return s, s.pipeline_state.q[2]

        return jax.lax.scan(body, state, jax.random.split(key, STEPS))[1]

    return np.asarray(run(jax.random.PRNGKey(0)))


def _check_mjx(name):
    margin = DROP[name][1]
    fixed = _drop_mjx(name, True)
    assert np.all(np.isfinite(fixed)) and fixed.min() > margin, fixed.min()
    assert _drop_mjx(name, False).min() < 0.0  # Brax's model: through the floor


def test_upside_down_ant_stays_on_the_floor_on_mjx():
    _check_mjx("ant")


@pytest.mark.slow
def test_upside_down_humanoid_stays_on_the_floor_on_mjx():
    _check_mjx("humanoid")

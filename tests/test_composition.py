"""Skill geometry and composition metrics against hand-built encoders, displacements and
a hand-built agent whose answers are known."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sags_brax import composition as cp
from sags_brax import planning
from sags_brax.agent import Agent
from sags_brax.envs.amoeba import TURN_STEP
from sags_brax.planning import Policy

GRID = np.stack(np.meshgrid(np.linspace(-1, 1, 7), np.linspace(-1, 1, 7)), -1).reshape(-1, 2)


def grads_of(fn):
    """Latents and (x, y) gradients of a hand-built encoder on obs [x, y, 1, 0]."""
    lat, g = planning.latent_gradients(fn, GRID, jnp.asarray([0.0, 0.0, 1.0, 0.0]), (0, 1))
    return np.asarray(lat), np.asarray(g)


# ------------------------------------------------------------------ gradient angles
@pytest.mark.parametrize("fn, want", [
    (lambda o: jnp.stack([o[0] + o[1], o[0] - o[1]]), 90.0),
    (lambda o: jnp.stack([o[0], 2 * o[0]]), 0.0),
    (lambda o: jnp.stack([o[0], -3 * o[0]]), 0.0),       # opposite signs: same line
    (lambda o: jnp.stack([o[0], o[0] + o[1]]), 45.0),
    (lambda o: jnp.stack([o[0] ** 2 + 3 * o[0], o[1] ** 3 + o[1]]), 90.0),  # nonlinear
])
def test_gradient_angle_of_known_encoders(fn, want):
    _, g = grads_of(fn)
    assert g.shape == (len(GRID), 2, 2)
    res = cp.gradient_angle(g)
    assert res["mean_deg"] == pytest.approx(want, abs=1e-3)
    assert res["points"] == len(GRID)


def test_gradient_angle_skips_flat_points_and_needs_two_skills():
    g = np.zeros((3, 2, 2))
    g[0] = [[1, 0], [0, 1]]
    g[1] = [[1, 0], [1, 1]]       # 45 degrees
    assert cp.gradient_angle(g)["mean_deg"] == pytest.approx(67.5)
    assert cp.gradient_angle(np.zeros((4, 2, 2)))["points"] == 0
    with pytest.raises(ValueError):
        cp.gradient_angle(np.zeros((4, 3, 2)))


def test_signed_angle_tells_opposite_gradients_apart():
    _, g = grads_of(lambda o: jnp.stack([o[0], -o[0]]))
    res = cp.gradient_angle(g)
    assert res["mean_deg"] == pytest.approx(0.0, abs=1e-3)
    assert res["signed_mean_deg"] == pytest.approx(180.0, abs=1e-3)


def test_direction_similarity_finds_the_duplicate_pair():
    lat, g = grads_of(lambda o: jnp.stack([o[0], 2 * o[0] + 1, o[1], -o[0] - o[1]]))
    ds = cp.direction_similarity(g, dup_deg=10.0)
    assert ds["pair"] == [0, 1]
    assert ds["max_abs_cos"] == pytest.approx(1.0)
    assert ds["min_line_angle_deg"] == pytest.approx(0.0, abs=1e-3)
    assert ds["near_duplicates"] == [[0, 1]]
    assert ds["distinct_directions"] == 3                 # x, y and the diagonal
    assert ds["even_spread_deg"] == pytest.approx(45.0)
    np.testing.assert_allclose(ds["coherence"], 1.0, atol=1e-6)  # linear: one direction
    np.testing.assert_allclose(np.asarray(ds["cos"])[0, 2], 0.0, atol=1e-6)
    fc = cp.field_correlation(lat)
    assert fc[0, 1] == pytest.approx(1.0) and fc[0, 2] == pytest.approx(0.0, abs=1e-6)


def test_distinct_directions_wraps_lines_at_180_degrees():
    d = [[math.cos(math.radians(a)), math.sin(math.radians(a))] for a in (0, 5, 90, 178)]
    assert cp.distinct_directions(d, 10.0) == 2           # {0, 5, 178 = -2} and {90}
    assert cp.distinct_directions(d, 1.0) == 4
    assert cp.distinct_directions(d[:1], 10.0) == 1


def test_coherence_of_a_radial_field_is_zero():
    # L = x^2 + y^2: gradients point outwards everywhere, no common direction
    _, g = grads_of(lambda o: jnp.stack([o[0] ** 2 + o[1] ** 2]))
    _, coh = cp.mean_directions(g)
    assert coh[0] == pytest.approx(0.0, abs=1e-6)


# ------------------------------------------------------------- composition (numpy)
def disp_from(deg):
    a = np.radians(np.asarray(deg, np.float64))
    return np.stack([np.cos(a), np.sin(a)], -1)


def test_linear_turn_is_monotone_with_zero_error():
    s = cp.composition_score(disp_from(np.linspace(0, 90, 11)))
    assert s["monotone_fraction"] == 1.0
    assert s["mean_error_deg"] == pytest.approx(0.0, abs=1e-9)
    assert s["arc_deg"] == pytest.approx(90.0)
    assert not s["ambiguous"]


def test_clockwise_turn_and_turns_across_180_degrees():
    s = cp.composition_score(disp_from(np.linspace(30, -60, 11)))
    assert s["monotone_fraction"] == 1.0 and s["arc_deg"] == pytest.approx(-90.0)
    s = cp.composition_score(disp_from(np.linspace(170, 190, 11)))   # crosses +-180
    assert s["monotone_fraction"] == 1.0
    assert s["mean_error_deg"] == pytest.approx(0.0, abs=1e-9)
    assert s["arc_deg"] == pytest.approx(20.0)


def test_one_reversal_costs_one_step():
    h = list(np.linspace(0, 90, 11))
    h[5] = 30.0                                       # 36 -> 30 between 4 and 5: back
    s = cp.composition_score(disp_from(h))
    assert s["monotone_fraction"] == pytest.approx(0.9)
    assert s["mean_error_deg"] == pytest.approx(15.0 / 9)   # 45 expected, 30 seen


def test_the_long_way_round_is_not_monotone():
    # from 0 to 90 degrees but turning clockwise through 270
    s = cp.composition_score(disp_from(np.linspace(0, -270, 11)))
    assert s["arc_deg"] == pytest.approx(90.0)
    assert s["monotone_fraction"] == 0.0
    # by hand: heading -27 k against the expected 9 k is 36 k degrees off, wrapped to
    # [0, 180]: 36, 72, 108, 144, 180, 144, 108, 72, 36 over the 9 interior points -> 100
    assert s["mean_error_deg"] == pytest.approx(100.0, abs=1e-6)


def test_error_against_the_linear_arc():
    # 3 points: the middle heading is 0 where 45 is expected
    s = cp.composition_score(disp_from([0, 0, 90]))
    assert s["mean_error_deg"] == pytest.approx(45.0)
    assert s["relative_error"] == pytest.approx(0.5)
    assert s["monotone_fraction"] == 1.0               # non-decreasing still counts


def test_headings_independent_of_scale_and_t_grid():
    d = disp_from(np.linspace(0, 60, 5)) * np.array([0.3, 0.5, 1, 2, 0.7])[:, None]
    s = cp.composition_score(d, t=np.linspace(0, 1, 5))
    assert s["mean_error_deg"] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(s["headings_deg"], np.linspace(0, 60, 5), atol=0.01)


def test_ambiguous_cases_are_flagged_and_left_out():
    same = cp.composition_score(disp_from([10, 12, 11, 10]))     # an agent ignoring w
    opposite = cp.composition_score(disp_from([0, 45, 100, 179]))
    still = cp.composition_score(np.array([[0.0, 0.0], [0.5, 0.5], [0, 1]]))
    assert same["ambiguous"] and opposite["ambiguous"] and still["ambiguous"]
    good = cp.composition_score(disp_from(np.linspace(0, 90, 11)))
    summ = cp.summarize_composition([same, opposite, good])
    assert summ["scored"] == 1 and summ["ambiguous"] == 2
    assert summ["monotone_fraction"] == 1.0 and summ["all_monotone"] == 1.0
    assert math.isnan(cp.summarize_composition([same])["monotone_fraction"])


def test_arc_interpolation_and_wrap():
    assert cp.arc_interpolation(math.radians(170), math.radians(-170), 0.5) == \
        pytest.approx(math.pi)
    assert cp.wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    np.testing.assert_allclose(cp.line_angle_deg([1, 0], [[0, 1], [-1, 0], [1, 1]]),
                               [90, 0, 45], atol=1e-6)
    np.testing.assert_allclose(cp.vector_angle_deg([1, 0], [[0, 1], [-1, 0]]), [90, 180])


def test_interpolation_weights():
    t, w = cp.interpolation_weights(4, 1, 3, 1.0, -1.0, points=5)
    np.testing.assert_allclose(t, [0, 0.25, 0.5, 0.75, 1])
    np.testing.assert_allclose(w[:, 1], 1 - t)
    np.testing.assert_allclose(w[:, 3], -t)
    assert np.all(w[:, [0, 2]] == 0)
    np.testing.assert_allclose(np.abs(w).sum(-1), 1.0)  # attention stays L1-normalised
    with pytest.raises(ValueError):
        cp.interpolation_weights(4, 2, 2)
    with pytest.raises(ValueError):
        cp.interpolation_weights(2, 0, 2)


# ------------------------------------------------------------ a hand-built agent
class SteeringAgent(Agent):
    """A policy that knows the answer: it turns on the spot to the heading atan2(w1, w0)
    (to the nearest 9 degrees the Amoeba can turn to), then drives straight; its encoder
    is L(s) = (x, y), so the gradients are the x and y axes."""

    def policy(self, policy_params=None, enc_params=None):
        def act(obs, w, key, temperature):
            err = cp_wrap(jnp.arctan2(w[1], w[0]) - jnp.arctan2(obs[3], obs[2]))
            turn = jnp.where(err > TURN_STEP / 2, 1, jnp.where(err < -TURN_STEP / 2, -1, 0))
            move = jnp.where(turn == 0, 1, 0)
            return jnp.stack([move, turn]).astype(jnp.float32)   # (move, turn)

        return Policy(self.env, act, lambda feat: feat[..., :2])


def cp_wrap(a):
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


@pytest.fixture(scope="module")
def steering():
    from sags_brax.config import Config

    return SteeringAgent(Config(skills=2, hidden_layers=1, hidden_size=8), {}, {})


def test_hand_built_agent_composes_as_predicted(steering):
    res = cp.agent_composition(steering, points=11, steps=50)
    assert res["scored"] == 4 and res["ambiguous"] == 0
    assert res["monotone_fraction"] == 1.0
    # By hand: w(t) = ((1 - t), t) asks for the heading atan2(t, 1 - t) = 6.3, 14.0, 23.2,
    # 33.7, 45, 56.3, 66.8, 76.0, 83.7 degrees at t = 0.1 ... 0.9; the agent turns in
    # 9-degree steps until within 4.5 degrees of it, so it drives at 9, 18, ..., 81: exactly
    # the linear 90 t. The error is 0 (each wanted heading is > 0.5 degrees from a tie).
    grid = 9.0 * np.arange(11)
    assert res["mean_error_deg"] == pytest.approx(0.0, abs=1e-2)
    for case in res["cases"]:
        assert abs(case["arc_deg"]) == pytest.approx(90.0, abs=1e-3)
        assert case["mean_error_deg"] == pytest.approx(0.0, abs=1e-2)
        h0 = 0.0 if case["ci"] > 0 else 180.0                 # +-e_0: heading 0 or 180
        turn = 1.0 if (case["ci"] > 0) == (case["cj"] > 0) else -1.0   # towards +-e_1
        want = h0 + turn * grid
        got = np.asarray(case["headings_deg"])
        np.testing.assert_allclose(cp.wrap_angle(np.radians(got - want)), 0.0, atol=1e-3)


def test_hand_built_agent_geometry(steering):
    geo = cp.skill_geometry(steering, grid=5)
    assert geo["gradient_angle"]["mean_deg"] == pytest.approx(90.0)
    # grid 5 over [-1, 1]: the interior |x|, |y| <= 0.7 is the middle 3 x 3
    assert geo["gradient_angle_interior"]["points"] == 9
    assert geo["gradient_angle_interior"]["mean_deg"] == pytest.approx(90.0)
    assert geo["mean_direction_angle_deg"] == pytest.approx(90.0)
    assert geo["alignment"]["mean_deg"] == pytest.approx(0.0, abs=1e-3)
    assert geo["direction_similarity"]["distinct_directions"] == 2
    assert geo["field_correlation_max"] == pytest.approx(0.0, abs=1e-6)


class CurvedAgent(SteeringAgent):
    """The steering policy with the encoder L = (x, y + x^2 / 2): grad L0 = (1, 0) and
    grad L1 = (x, 1), at right angles on x = 0 and 45 degrees apart on x = +-1."""

    def policy(self, policy_params=None, enc_params=None):
        pol = super().policy()
        return Policy(pol.env, pol.act, lambda obs: jnp.stack(
            [obs[..., 0], obs[..., 1] + 0.5 * obs[..., 0] ** 2], axis=-1))


def test_gradient_angles_of_a_curved_field():
    """By hand, grid 5 (x in -1, -0.5, 0, 0.5, 1): pointwise angles atan(1 / |x|) =
    45, 63.43, 90, 63.43, 45 -> mean 61.37; the interior |x|, |y| <= 0.7 keeps
    x in -0.5, 0, 0.5 -> 72.29; the mean directions (1, 0) and (0, 1) -> 90."""
    from sags_brax.config import Config

    geo = cp.skill_geometry(CurvedAgent(Config(skills=2, hidden_layers=1, hidden_size=8),
                                        {}, {}), grid=5)
    a = np.degrees(np.arctan(2.0))
    assert geo["gradient_angle"]["mean_deg"] == pytest.approx((90 + 2 * 45 + 2 * a) / 5,
                                                              abs=1e-3)
    assert geo["gradient_angle_interior"]["mean_deg"] == pytest.approx((90 + 2 * a) / 3,
                                                                       abs=1e-3)
    assert geo["mean_direction_angle_deg"] == pytest.approx(90.0, abs=1e-3)


def test_untrained_agent_wrappers_run(tiny_config, eval_records):
    from sags_brax.agent import untrained

    agent = untrained(tiny_config(skills=3))
    res = cp.agent_composition(agent, points=5, steps=10)
    assert res["scored"] + res["ambiguous"] == 3 * 4 and len(res["cases"]) == 12
    assert res["scored"] == sum(not c["ambiguous"] for c in res["cases"])
    # every pair of skills with every sign choice, once each
    assert sorted((c["i"], c["j"], c["ci"], c["cj"]) for c in res["cases"]) == sorted(
        (i, j, ci, cj) for (i, j) in [(0, 1), (0, 2), (1, 2)] for (ci, cj) in cp.SIGNS)
    del eval_records[:]
    al = cp.agent_alignment(agent, steps=10, grid=5)
    # recomputed: the mean unit gradient of each L_i over the 5 x 5 lattice of [-1, 1]^2
    # (the encoder differentiated here), and the angle of each one-hot skill's
    # displacement in the alignment's own rollouts (w = +e_i, then -e_i) from +-that
    xs = np.linspace(-1.0, 1.0, 5)
    xy = np.stack(np.meshgrid(xs, xs), axis=-1).reshape(-1, 2)
    grads = np.asarray(jax.vmap(jax.jacfwd(agent.encode))(xy.astype(np.float32)),
                       np.float64)  # [points, skill, xy]
    d = (grads / np.linalg.norm(grads, axis=-1, keepdims=True)).mean(axis=0)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    (rec,) = eval_records
    assert rec["w"].tolist() == np.concatenate([np.eye(3), -np.eye(3)]).tolist()
    disp = rec["pos"][:, -1] - rec["pos"][:, 0]
    moved = np.linalg.norm(disp, axis=-1)
    cos = (disp * np.concatenate([d, -d])).sum(-1) / np.maximum(moved, 1e-12)
    # a skill that does not move scores chance, 90 degrees
    want = np.where(moved > 1e-9, np.degrees(np.arccos(np.clip(cos, -1, 1))), 90.0)
    assert (moved > 1e-9).sum() >= 2, moved  # and some do move
    np.testing.assert_allclose(al["per_skill_deg"], want, atol=0.006)  # rounded to 0.01
    assert al["mean_deg"] == pytest.approx(want.mean(), abs=1e-6)


class SkewAgent(SteeringAgent):
    """The steering policy with the encoder L = (x, x + y): the mean gradient directions
    are (1, 0) and (1, 1) / sqrt 2, while the one-hot skills drive along the axes."""

    def policy(self, policy_params=None, enc_params=None):
        pol = super().policy()
        return Policy(pol.env, pol.act, lambda obs: jnp.stack(
            [obs[..., 0], obs[..., 0] + obs[..., 1]], axis=-1))


def test_alignment_of_a_skewed_field():
    """By hand: w = +e_0 drives along +x, the gradient of L_0 (0 degrees off); w = +e_1
    turns to 90 degrees and drives along +y, 45 degrees off (1, 1); -e_0 and -e_1 the
    same, mirrored. In order +e_0, +e_1, -e_0, -e_1: 0, 45, 0, 45 -> mean 22.5."""
    from sags_brax.config import Config

    agent = SkewAgent(Config(skills=2, hidden_layers=1, hidden_size=8), {}, {})
    al = cp.agent_alignment(agent, steps=50, grid=5)
    np.testing.assert_allclose(al["per_skill_deg"], [0.0, 45.0, 0.0, 45.0], atol=0.01)
    assert al["mean_deg"] == pytest.approx(22.5, abs=0.01)

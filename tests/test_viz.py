"""Every figure function draws a non-empty image of the right size on a tiny agent."""

import json
import os

import matplotlib.image
import numpy as np
import pytest

from sags_brax import viz
from sags_brax.cli import main
from sags_brax.rundir import RunDir

DPI = 40


def untrained(tiny_config, skills=None):
    from sags_brax.agent import untrained as fresh

    return fresh(tiny_config(skills=skills))


@pytest.fixture(scope="module")
def agent(tiny_config):
    return untrained(tiny_config, 2)


def check_png(path, size_in):
    """A PNG of ``size_in`` inches at DPI, not blank."""
    assert os.path.getsize(path) > 0
    img = matplotlib.image.imread(path)
    w, h = size_in
    assert img.shape[:2] == (round(h * DPI), round(w * DPI))
    assert img[..., :3].std() > 0.01          # something was drawn


def check(paths, size_in):
    assert [os.path.splitext(p)[1] for p in paths] == [".png", ".pdf"]
    check_png(paths[0], size_in)
    with open(paths[1], "rb") as fh:
        assert fh.read(5) == b"%PDF-"


@pytest.mark.parametrize("fn, kw, kind", [
    (viz.skill_paths, dict(steps=20), "skill_paths"),
    (viz.skill_paths, dict(steps=20, skills=[[0.3, -0.7]]), "skill_paths"),
    (viz.interpolation_paths, dict(steps=20, points=5), "interpolation"),
    (viz.random_skill_paths, dict(steps=20, count=16), "random_skills"),
    (viz.planning_paths, dict(max_steps=30, targets=[(0.5, 0.5), (-0.3, 0.2)]), "planning"),
    (viz.waypoint_path, dict(max_steps=40), "waypoints"),
])
def test_path_figures(agent, tmp_path, fn, kw, kind):
    paths = fn(agent, str(tmp_path / kind), dpi=DPI, **kw)
    check(paths, viz.SIZES[kind])


@pytest.mark.parametrize("skills, rows, cols", [(2, 1, 2), (5, 2, 4)])
def test_latent_field_has_one_panel_per_skill(tmp_path, skills, rows, cols, tiny_config):
    a = untrained(tiny_config, skills)
    paths = viz.latent_field(a, str(tmp_path / "lf"), grid=9, arrows=5, dpi=DPI)
    pw, ph = viz.SIZES["latent_field"]
    check(paths, (pw * cols, ph * rows))


def test_latent_field_values_match_the_encoder(agent):
    xy, lat, grads = viz.batched.latent_field(agent, 5)
    feat = np.tile(np.asarray(agent.spec.field_base()), (25, 1))
    feat[:, :2] = xy.reshape(-1, 2)
    np.testing.assert_allclose(lat.reshape(-1, 2), agent.encode(feat), rtol=1e-4, atol=1e-4)
    assert grads.shape == (5, 5, 2, 2)
    assert xy[0, -1, 0] == 1.0 and xy[-1, 0, 1] == 1.0    # row = y, column = x


def test_batched_rollouts_match_agent_rollout(agent):
    w = np.array([[1.0, 0.0], [-0.5, 0.5]], np.float32)
    recs = viz.batched.rollouts(agent, w, 15, 0.0)
    assert recs["obs"].shape == (2, 16, 4) and recs["pos"].shape == (2, 16, 2)
    one = agent.rollout(w[1], 15, alpha=0.0)
    assert set(one) == set(recs)
    for k, v in one.items():
        np.testing.assert_allclose(recs[k][1], v, atol=1e-5)


def test_training_curves_from_a_run_and_from_records(tiny_run, tmp_path):
    size = viz.SIZES["training_curves"]
    check(viz.training_curves(tiny_run, str(tmp_path / "a"), dpi=DPI), size)
    recs = RunDir(tiny_run).metrics()
    assert recs and {"env_steps", "log_q", "entropy"} <= set(recs[0])
    two = viz.training_curves([recs, tiny_run], str(tmp_path / "b"), labels=["x", "y"],
                              title="t", dpi=DPI)
    check(two, size)
    partial = [{"env_steps": 10, "log_q": 0.1}, {"env_steps": 20, "log_q": 0.2}]
    check(viz.training_curves(partial, str(tmp_path / "c"), dpi=DPI), size)


@pytest.mark.parametrize("fn, kw", [
    (viz.planning_paths, dict(max_steps=30)),  # 8 targets, the longest labels
    (viz.skill_paths, dict(steps=20)),
    (viz.interpolation_paths, dict(steps=20, points=5)),
])
def test_legend_and_labels_lie_inside_the_figure(agent, monkeypatch, fn, kw):
    """Fig. 6's legend was cut off at the right edge (and its y label at the left): at
    the figures' own size and dpi, the legend, the axis labels and the title lie inside."""
    figs = []
    monkeypatch.setattr(viz, "save", lambda fig, *a, **k: figs.append(fig) or [])
    fn(agent, "unused", **kw)
    (fig,) = figs
    fig.draw_without_rendering()  # the constrained layout runs at draw time
    ax = fig.axes[0]
    (legend,) = [a.get_legend() for a in fig.axes if a.get_legend() is not None]
    edge = fig.bbox
    for artist in (legend, ax.xaxis.label, ax.yaxis.label, ax.title):
        box = artist.get_window_extent()
        assert edge.x0 <= box.x0 <= box.x1 <= edge.x1, (artist, box, edge)
        assert edge.y0 <= box.y0 <= box.y1 <= edge.y1, (artist, box, edge)
    assert len(legend.get_texts()) >= 2  # one entry per path drawn


def test_save_replaces_the_extension(agent, tmp_path):
    paths = viz.skill_paths(agent, str(tmp_path / "sub" / "x.png"), steps=20, dpi=DPI,
                            formats=("png",))
    assert paths == [str(tmp_path / "sub" / "x.png")]


def test_paper_figures_names(agent, tiny_run, tmp_path):
    seen = []
    small = {"latent_field": dict(grid=9), "skill_paths": dict(steps=20),
             "interpolation": dict(steps=20, points=5), "random_skills": dict(steps=20,
                                                                              count=16),
             "planning": dict(max_steps=30, targets=[(0.5, 0.5), (-0.3, 0.2)]),
             "waypoints": dict(max_steps=40)}
    out = viz.paper_figures(agent, str(tmp_path), metrics=tiny_run, formats=("png",),
                            dpi=DPI, progress=seen.append, options=small)
    assert list(out) == list(viz.FIGURE_KINDS) == seen
    names = sorted(os.path.basename(p[0]) for p in out.values())
    assert names == sorted(["fig1_latent_field_n2.png", "fig2_skill_paths_n2.png",
                            "fig3_interpolation_n2.png", "fig4_random_skills_n2.png",
                            "fig6_planning_n2.png", "fig7_waypoints_n2.png",
                            "training_curves_n2.png"])
    assert viz.figure_name("latent_field", 8) == "fig8_latent_field_n8"
    assert viz.figure_name("interpolation", 8) == "fig5_interpolation_n8"
    with pytest.raises(ValueError):
        viz.figure_name("nope", 2)
    with pytest.raises(ValueError):
        viz.paper_figures(agent, str(tmp_path), options={"fig9": {}})


def test_skill_labels():
    assert viz.skill_label([1.0, -0.0]) == "(+1.00, +0.00)"
    assert viz.skill_label(np.eye(8)[3] * -0.5) == "w3=-0.50"
    assert viz.default_skills(2).shape == (8, 2)
    assert viz.default_skills(3).shape == (6, 3)


def test_figures_cli(tiny_run, tmp_path, capsys):
    out = tmp_path / "figs"
    code = main(["figures", "--run", tiny_run, "--out", str(out), "--formats", "png",
                 "--only", "latent_field,training_curves", "--dpi", str(DPI), "--measure"])
    assert code == 0
    printed = capsys.readouterr().out.split()
    assert sorted(os.listdir(out)) == ["fig1_latent_field_n2.png", "geometry_n2.json",
                                       "training_curves_n2.png"]
    assert str(out / "fig1_latent_field_n2.png") in printed
    geo = json.loads((out / "geometry_n2.json").read_text())
    # the mean angle between the lines of grad L_0 and grad L_1 over the 21 x 21 lattice
    # of Amoeba's arena [-1, 1]^2, recomputed here: the run's encoder differentiated, then
    # the angles in numpy
    import jax

    import sags_brax

    agent = sags_brax.load(tiny_run)
    g = geo["grid"]
    xs = np.linspace(-1.0, 1.0, g, dtype=np.float32)
    xy = np.stack(np.meshgrid(xs, xs), axis=-1).reshape(-1, 2)
    grads = np.asarray(jax.vmap(jax.jacfwd(agent.encode))(xy), np.float64)  # [., skill, xy]
    g0, g1 = grads[:, 0], grads[:, 1]
    cos = np.abs((g0 * g1).sum(-1)) / np.linalg.norm(g0, axis=-1) / np.linalg.norm(g1, axis=-1)
    angle = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    assert geo["gradient_angle"]["points"] == g * g == 441
    # (float64 here: the jacobian's rows and columns swapped are 0.06 degree off)
    assert geo["gradient_angle"]["mean_deg"] == pytest.approx(angle.mean(), abs=1e-6)
    assert geo["gradient_angle"]["median_deg"] == pytest.approx(np.median(angle), abs=1e-6)


@pytest.mark.parametrize("argv, message", [
    (["--only", "fig9"], "unknown figure kind fig9"),
    (["--formats", "gif"], "unknown format gif"),
    (["--dpi", "5"], "--dpi 5 is out of range"),
])
def test_figures_cli_errors(tiny_run, tmp_path, capsys, argv, message):
    code = main(["figures", "--run", tiny_run, "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err


def test_figures_cli_missing_run(tmp_path, capsys):
    code = main(["figures", "--run", str(tmp_path / "none"), "--out", str(tmp_path)])
    assert code == 2 and "does not exist" in capsys.readouterr().err

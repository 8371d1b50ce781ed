"""Offscreen rendering: frames show the body where it is, markers where they should be,
videos are written atomically and read back, bad inputs and missing GL give one clear
error. The tests that draw (fixture ``gl``) are skipped, with the reason, only if no GL
backend at all can be loaded; input checks and the missing-GL message run regardless."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from sags_brax import render

W, H = 320, 240
T = 31


def path_poses():
    """The body drives along y = -0.5 from x = -0.6 to 0.6, heading 0: 0.04 per frame."""
    x = np.linspace(-0.6, 0.6, T)
    return np.stack([x, np.full(T, -0.5), np.zeros(T)], -1)


GOAL = [0.5, 0.5]
ROUTE = [[-0.2, -0.5], [0.0, 0.5]]  # the first on the path (reached at frame 10)


@pytest.fixture(scope="module")
def tiles(gl):
    """Two tiles side by side: [goal (never reached), waypoints], no trail."""
    p = path_poses()
    return render.render_frames([p, p], goals=[GOAL, None], waypoints=[None, ROUTE],
                                env="planar", width=W, height=H, camera="top", trail=False)


def px(xy, tile=0):
    r, c = render.world_to_pixel(xy, "top", W, H, env="planar")
    return int(round(r)), int(round(c)) + tile * W


def is_red(rgb):
    r, g, b = (int(v) for v in rgb)
    return r > 180 and g < 100 and b < 100


def is_green(rgb):
    r, g, b = (int(v) for v in rgb)
    return g > 150 and r < 100 and b < 100


def blue_centroid(img):
    """Centre of the body's blue pixels (the puck), as (row, col)."""
    f = img.astype(int)
    mask = (f[..., 2] > f[..., 1] + 60) & (f[..., 2] > f[..., 0] + 80)
    rows, cols = np.nonzero(mask)
    assert rows.size > 10, "no body in the frame"
    return rows.mean(), cols.mean()


def test_frames_shape_and_not_blank(tiles):
    assert tiles.shape == (T, H, 2 * W, 3) and tiles.dtype == np.uint8
    assert tiles.std() > 20 and len(np.unique(tiles[0].reshape(-1, 3), axis=0)) > 50


def test_body_is_where_the_pose_says_and_moves(tiles):
    for t in (0, 15, T - 1):
        want = render.world_to_pixel(path_poses()[t, :2], "top", W, H, env="planar")
        got = blue_centroid(tiles[t, :, :W])
        assert abs(got[0] - want[0]) < 3 and abs(got[1] - want[1]) < 3, (t, got, want)
    assert np.abs(tiles[0].astype(int) - tiles[-1].astype(int)).sum() > 1000


def test_heading_nose_points_along_heading(gl):
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2]])
    fr = render.render_frames([poses], env="planar", width=W, height=H, trail=False,
                              layout="sequence")
    for img, d in ((fr[0], (0.09, 0.0)), (fr[1], (0.0, 0.09))):
        r, c = px(d)
        rgb = img[r, c].astype(int)
        assert rgb[0] > 180 and 60 < rgb[1] < 200 and rgb[2] < 80, rgb  # orange nose


def test_goal_marker_where_it_should_be(tiles):
    r, c = px(GOAL)
    for t in (0, T - 1):
        assert is_red(tiles[t, r, c]), tiles[t, r, c]
        assert not is_red(tiles[t, r + 12, c])  # and small: 0.05 is about 5 pixels
    assert not is_red(tiles[0, r, c + W])  # the other tile has no goal there


def test_waypoints_turn_green_when_reached(tiles):
    r, c = px(ROUTE[0], tile=1)
    assert is_red(tiles[5, r, c])  # not reached yet (the body is at x = -0.4)
    assert is_green(tiles[20, r, c])  # reached at frame 10, the body is now at x = 0.2
    r2, c2 = px(ROUTE[1], tile=1)
    assert is_red(tiles[-1, r2, c2])  # never reached


def test_trail_is_drawn_behind_the_body(gl):
    p = path_poses()
    fr = render.render_frames([p], env="planar", width=W, height=H, trail=True)
    r, c = px([0.0, -0.5])
    teal = lambda v: int(v[1]) > int(v[0]) + 60 and int(v[2]) > int(v[0]) + 60
    assert not teal(fr[0, r, c]) and teal(fr[-1, r, c])


def test_sequence_layout_and_angled_camera(gl):
    p = path_poses()[:8]
    fr = render.render_frames([p, p[::-1]], env="planar", layout="sequence", hold=3, width=160,
                              height=120, camera="angled")
    assert fr.shape == (8 + 3 + 8 + 3, 120, 160, 3)
    np.testing.assert_array_equal(fr[8], fr[10])  # held


def test_mp4_written_atomically_and_readable(gl, tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "sub" / "clip.mp4"
    p = path_poses()
    res = render.render_poses([p, p[::-1], p], out, goals=GOAL, env="planar", width=160, height=120,
                              fps=10, layout="tile", cols=2)
    assert res["path"] == str(out) and out.is_file() and res["frames"] == T
    assert res["fps_render"] > 0 and res["images"] == 3 * T
    assert (res["width"], res["height"]) == (320, 240)
    video = iio.imread(out, plugin="pyav") if _has_pyav() else iio.imread(out)
    assert video.shape == (T, 240, 320, 3)
    assert video[:, :120, :160].std() > 10  # a tile with content
    assert np.all(video[:, 120:, 160:].astype(int) < 80)  # the empty fourth cell
    assert os.listdir(out.parent) == ["clip.mp4"]  # no temp file left


def _has_pyav():
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


def test_no_half_written_video_on_error(gl, tmp_path, monkeypatch):
    calls = []
    real = render.scene.decorate

    def failing(*a, **k):
        calls.append(1)
        if len(calls) > 5:
            raise RuntimeError("boom")
        return real(*a, **k)

    monkeypatch.setattr(render.scene, "decorate", failing)
    with pytest.raises(RuntimeError, match="boom"):
        render.render_poses([path_poses()], tmp_path / "x.mp4", env="planar", width=64,
                            height=48)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("kwargs,match", [
    (dict(goals=[1.5, 0.0]), r"goal \[1.5, 0.0\] is outside the arena"),
    (dict(waypoints=[[0.1, 0.2, 0.3]]), r"waypoint must be points of 2 numbers \(x, y\)"),
    (dict(width=321), "width must be an even number"),
    (dict(camera="side"), "unknown camera 'side'; allowed: top, angled"),
    (dict(layout="grid"), "unknown layout 'grid'"),
    (dict(radius=-0.1), "radius -0.1 is out of range; allowed: a finite number > 0"),
    (dict(env="ant"), r"a rollout of ant must be qpos \[T, 15\], got shape \(3, 3\)"),
    (dict(env="nope"), "unknown env 'nope'"),
])
def test_bad_inputs_give_one_clear_error(kwargs, match):
    from sags_brax.errors import InputError

    with pytest.raises(render.RenderError, match=match) as e:
        render.render_frames([path_poses()[:3]], **{"env": "planar", **kwargs})
    assert "\n" not in str(e.value) and isinstance(e.value, InputError)


def test_bad_video_suffix(tmp_path):
    with pytest.raises(render.RenderError, match="must end in .mp4 or .gif"):
        render.render_poses([path_poses()[:3]], tmp_path / "x.avi", env="planar")


def test_missing_gl_names_backend_and_package(monkeypatch):
    def no_gl(name):
        raise ImportError(f"lib{name.upper()}.so: cannot open shared object file")

    monkeypatch.setattr(render.gl, "_GL", None)
    monkeypatch.setattr(render.gl, "_USER_GL", "")
    monkeypatch.setattr(render.gl, "_context_class", no_gl)
    with pytest.raises(render.RenderError) as e:
        render.gl_backend()
    msg = str(e.value)
    assert "\n" not in msg
    for s in ("MUJOCO_GL=egl", "libegl1", "MUJOCO_GL=osmesa", "libosmesa6", "cannot open"):
        assert s in msg, msg
    monkeypatch.setattr(render.gl, "_USER_GL", "osmesa")
    with pytest.raises(render.RenderError, match="MUJOCO_GL=osmesa failed") as e:
        render.gl_backend()
    assert "egl" not in str(e.value).replace("osmesa", "")


def test_cli_missing_gl_prints_one_line(monkeypatch, capsys, tmp_path):
    from sags_brax import cli

    monkeypatch.setattr(render.gl, "_GL", None)
    monkeypatch.setattr(render.gl, "_USER_GL", "")
    monkeypatch.setattr(render.gl, "_context_class",
                        lambda name: (_ for _ in ()).throw(ImportError("no " + name)))
    rc = cli.main(["render", "--run", str(tmp_path), "--out", str(tmp_path / "a.mp4")])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1
    assert err.startswith("sags-brax: error: no OpenGL") and "libosmesa6" in err


# ------------------------------------------------------------------ with an agent


def untrained_agent(env: str = "amoeba", **changes):
    """An agent with freshly initialised networks (no training)."""
    import sags_brax
    from sags_brax.agent import untrained

    return untrained(sags_brax.Config.for_env(env, skills=2, **changes))


@pytest.fixture(scope="module")
def agent():
    return untrained_agent("amoeba")


def test_render_agent_skills_random_and_goal(gl, agent, tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "agent.mp4"
    res = render.render_agent(agent, out, skills=[[0.5, -0.5]], random=1, goal=[0.5, 0.5],
                              steps=12, width=96, height=64, fps=10)
    assert len(res["clips"]) == 3 and res["clips"][0].startswith("skill 0.5,-0.5")
    assert res["clips"][2].startswith("goal 0.5,0.5")
    assert res["frames"] == 13 and (res["width"], res["height"]) == (192, 128)
    assert iio.imread(out).shape[0] == 13


def test_render_agent_rejects_bad_skill_before_work(agent, tmp_path):
    with pytest.raises(render.RenderError, match="has 3 entries; this agent has 2 skills"):
        render.render_agent(agent, tmp_path / "a.mp4", skills=[[1, 0, 0]])
    with pytest.raises(render.RenderError, match="nothing to film"):
        render.render_agent(agent, tmp_path / "a.mp4")
    assert not (tmp_path / "a.mp4").exists()


def test_cli_render_end_to_end(gl, agent, tmp_path, capsys):
    import jax

    from sags_brax import cli
    from sags_brax.rundir import RunDir
    from sags_brax.train import make_train

    run = str(tmp_path / "run")
    init, _ = make_train(agent.config)
    RunDir.create(run, agent.config).save_checkpoint(0, init(jax.random.PRNGKey(0)), keep=1)
    out = tmp_path / "cli.mp4"
    rc = cli.main(["render", "--run", run, "--out", str(out), "--skill", "-1,0",
                   "--waypoints", "0.1,0.1 -0.2,0.3", "--steps", "8", "--width", "64",
                   "--height", "48", "--layout", "sequence"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    res = json.loads(cap.out)
    assert res["frames"] >= 9 + 9 and out.is_file() and "frames/s" in cap.err
    for argv, match in ((["--goal", "2,0"], "outside the arena"),
                        (["--waypoints", "0.1,0.2 0.3"], "malformed waypoint"),
                        (["--skill", "1,0,0"], "has 3 entries; this agent has 2 skills"),
                        (["--out", str(tmp_path / "x.avi")], "must end in .mp4 or .gif")):
        rc = cli.main(["render", "--run", run, *argv])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and match in err, err
        assert err.startswith("sags-brax: error: ")


# ------------------------------------------------------------------ env specs and the suite


def test_film_a_given_spec(gl):
    """The low-level API films qpos for any env spec: a name, a spec or an env; the spec's
    first camera is the default."""
    import dataclasses

    import sags_brax

    spec = sags_brax.make("planar").spec
    flipped = dataclasses.replace(spec, render=dataclasses.replace(
        spec.render, cameras=("angled", "top")))
    p = path_poses()[:3]
    by_name = render.render_frames([p], env="planar", width=64, height=48, camera="angled")
    np.testing.assert_array_equal(render.render_frames([p], env=flipped, width=64, height=48),
                                  by_name)
    # records (a dict with qpos and pos) film the same as the qpos array
    rec = {"qpos": p, "pos": p[:, :2]}
    np.testing.assert_array_equal(render.render_frames(rec, env=spec, width=64, height=48,
                                                       camera="angled"), by_name)


# (a trained ant run is filmed in test_suite.py, where its eval and figures share kernels)
ANT_CONFIG = dict(hidden_layers=1, hidden_size=16, num_envs=2, episode_length=20,
                  buffer_size=4000, encoder_batch_size=8, batch_size=8, q_updates=1,
                  iterations=1)


@pytest.fixture(scope="module")
def ant_env():
    import sags_brax

    return sags_brax.make("ant")


def test_suite_body_filmed_by_tracking_camera(gl, ant_env):
    """Ant walks (its qpos moved along x) past a goal at 2,0: the camera follows the torso
    (the torso stays at the centre, the goal disc slides left), the goal turns green once
    within the arrival radius (1.0), and the frames change."""
    spec = ant_env.spec
    assert spec.render.track and spec.render.cameras[0] == "track"
    model = spec.render.model()
    T = 16
    q = np.tile(model.qpos0, (T, 1))
    q[:, 0] = np.linspace(0.0, 3.0, T)
    w, h = 160, 120
    fr = render.render_frames([q], goals=[2.0, 0.0], env=ant_env, width=w, height=h)
    assert fr.shape == (T, h, w, 3)
    assert len(np.unique(fr[0].reshape(-1, 3), axis=0)) > 20
    assert np.abs(fr[0].astype(int) - fr[-1].astype(int)).mean() > 5  # the view moves
    for t, colour in ((0, is_red), (T - 1, is_green)):
        r, c = render.world_to_pixel([2.0, 0.0], "track", w, h, env=ant_env, qpos=q[t])
        assert colour(fr[t, int(round(r)), int(round(c))]), (t, fr[t, int(r), int(c)])
    c0 = render.world_to_pixel([2.0, 0.0], "track", w, h, env=ant_env, qpos=q[0])[1]
    c1 = render.world_to_pixel([2.0, 0.0], "track", w, h, env=ant_env, qpos=q[T // 2])[1]
    assert c1 < c0 - 10  # the goal slides left as the camera follows the body to +x
    torso = render.world_to_pixel(q[5, :2], "track", w, h, env=ant_env, qpos=q[5], z=q[5, 2])
    assert np.allclose(torso, (h / 2, w / 2))
    side = render.render_frames([q[:2]], env=ant_env, width=64, height=48, camera="side")
    track = render.render_frames([q[:2]], env=ant_env, width=64, height=48)
    assert side.shape == (2, 48, 64, 3) and not np.array_equal(side[0], track[0])


def test_suite_input_errors_are_one_line(ant_env):
    """Ant's goals are x,y points of the unbounded plane: a 3-number goal, a negative radius
    or an arena camera are one-line InputErrors; a far goal is fine."""
    from sags_brax.commands.args import parse_point
    from sags_brax.errors import InputError

    agent = untrained_agent("ant", **ANT_CONFIG)
    for kwargs, match in ((dict(goal=[1.0, 2.0, 3.0]),
                           r"goal must be points of 2 numbers \(x, y\) for ant"),
                          (dict(goal=[2.0, 0.0], radius=-1.0),
                           "radius -1.0 is out of range; allowed: a finite number > 0"),
                          (dict(random=1, camera="top"),
                           "unknown camera 'top'; allowed: track, side"),
                          (dict(random=1, start=[1, 2, 3]), "start must be x,y")):
        with pytest.raises(InputError, match=match) as e:
            render.render_agent(agent, "/nonexistent/a.mp4", **kwargs)
        assert "\n" not in str(e.value)
    with pytest.raises(InputError, match=r"expected x,y \(2 numbers\) for ant"):
        parse_point("1,2,3", "goal", agent.spec)
    _, goals, _, settings = render.check_request(agent, goal=[100.0, -50.0])
    assert settings.radius == 1.0 and goals[0].tolist() == [[100.0, -50.0]]
    assert (settings.alpha, settings.rule) == (0.01, "direction")  # render's alpha
    with pytest.raises(InputError, match=r"expected x \(1 number\) for halfcheetah"):
        parse_point("1,2", "goal", render.resolve("halfcheetah")[0])

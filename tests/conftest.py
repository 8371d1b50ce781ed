"""Shared test setup. CI runs ``pytest -m "not slow" -n 2 --dist loadfile`` (two
pytest-xdist workers, each file's tests on one of them) on 2 cores within 20 minutes, and
most of that time is tracing and compiling, not running: an MJX program (a suite env's
step, rollout or plan) takes 10 to 12 s to trace and 13 to 24 s to compile there. So
tests share what they compile: one jitted ``reset`` / ``step`` per env and module, one
trained suite run that the eval, video and figure tests all use, rollouts of one shape
(``sags_brax.batched`` compiles once per agent structure and shape; ``kernels(agent).traces``
counts the traces), and JAX's persistent cache across the session (below)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import pytest  # noqa: E402

_CREATED: list[str] = []  # the session's cache directory, when this process made it


def pytest_configure(config):
    """Many tests compile the same small programs (each ``make_train`` is a new closure,
    so JAX's in-memory cache misses); JAX's persistent cache, in a directory fresh for
    this session (removed at its end; ``SAGS_BRAX_TEST_CACHE=DIR`` uses and keeps DIR),
    compiles each once. ``SAGS_BRAX_COMPILE_CACHE=0`` turns it off."""
    import tempfile

    from sags_brax.programs import enable_cache

    path = os.environ.get("SAGS_BRAX_TEST_CACHE")
    if not path:
        path = tempfile.mkdtemp(prefix="sags-jit-")
        _CREATED.append(path)
    # pytest-xdist's workers start after this hook and inherit the environment: all of
    # them then share this one cache, so a program is compiled once per session
    os.environ["SAGS_BRAX_TEST_CACHE"] = path
    os.environ.setdefault("SAGS_BRAX_CACHE", path)  # the CLI's main() uses the same one
    enable_cache(path)


def pytest_unconfigure(config):
    """Remove the session's cache directory (some hundred MB) if this process made it:
    pytest-xdist's workers inherit its path and end before the process that made it."""
    import shutil

    for path in _CREATED:
        shutil.rmtree(path, ignore_errors=True)


def _assert_noise_drawn_ahead_acts_as_the_key(learner, params, obs, w, temperatures):
    import jax
    import numpy as np

    key = jax.random.PRNGKey(3)
    noise = learner.noise(key, obs.shape[0])
    for t in temperatures:
        by_key = learner.act(params, obs, w, key, t)
        ahead = learner.act(params, obs, w, None, t, noise=noise)
        for x, y in zip(by_key, ahead, strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    return noise, ahead


@pytest.fixture(scope="session")
def assert_noise_drawn_ahead_acts_as_the_key():
    """``check(learner, params, obs, w, temperatures)``: ``learner.act`` on
    ``learner.noise(key, batch)`` gives, at each temperature, the actions, stored actions
    and entropies of ``act`` on ``key`` (the trainer's collection draws each step's noise
    ahead); returns the last temperature's with that noise."""
    return _assert_noise_drawn_ahead_acts_as_the_key


def _tiny_config(**changes):
    from sags_brax.config import Config

    base = dict(skills=2, iterations=2, num_envs=8, episode_length=50, buffer_size=800,
                q_updates=10, batch_size=32, encoder_batch_size=50, checkpoint_every=1)
    base.update(changes)
    return Config(**base)


@pytest.fixture(scope="session")
def tiny_config():
    """``tiny_config(**changes)``: a config that trains in a second or two, for tests of
    plumbing, not of quality (a fixture: test modules do not import this one)."""
    return _tiny_config


@pytest.fixture
def eval_records(monkeypatch):
    """The rollouts and plans ``sags_brax.batched`` runs in this test (an eval's, say), in
    order: dicts of ``kind`` (``rollouts`` or ``plans``), ``agent``, ``steps``, ``alpha``,
    ``random``, ``w`` (rollouts) or ``goals`` (plans: the waypoints ``[B, k, P]``),
    ``pos`` (the positions ``[B, steps + 1, P]``) and, for plans, ``reached``: for tests
    that recompute a metric from the records by themselves."""
    import inspect

    import numpy as np

    from sags_brax import batched

    calls: list[dict] = []

    def spy(kind, real):
        sig = inspect.signature(real)

        def run(*args, **kwargs):
            out = real(*args, **kwargs)
            a = sig.bind(*args, **kwargs)
            a.apply_defaults()
            a = a.arguments
            recs = out if kind == "rollouts" else out[0]
            alpha = a["alpha"] if kind == "rollouts" else a["settings"].alpha
            rec = {"kind": kind, "agent": a["agent"], "alpha": float(alpha),
                   "random": bool(a["random"]), "pos": np.asarray(recs["pos"])}
            if kind == "rollouts":
                rec.update(w=np.asarray(a["w"]), steps=int(a["steps"]))
            else:
                rec.update(goals=np.asarray(a["waypoints"]), steps=int(a["max_steps"]),
                           reached=np.asarray(out[1]))
            calls.append(rec)
            return out

        return run

    monkeypatch.setattr(batched, "rollouts", spy("rollouts", batched.rollouts))
    monkeypatch.setattr(batched, "plans", spy("plans", batched.plans))
    return calls


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory, tiny_config):
    """A finished 2-iteration run directory (no final eval)."""
    import sags_brax

    out = str(tmp_path_factory.mktemp("runs") / "tiny")
    sags_brax.train(tiny_config(), out=out, progress=False, evaluate_at_end=False)
    return out


@pytest.fixture(scope="session")
def gl():
    """The offscreen GL backend; the tests that draw are skipped, with the reason, only if
    none at all can be loaded."""
    from sags_brax import render

    try:
        return render.gl_backend()
    except render.RenderError as e:
        print(f"render tests skipped: {e}")
        pytest.skip(f"no GL backend can be loaded: {e}")

"""The cache of compiled training and eval programs (``sags_brax.compile_cache.compiled``):
what it keys on, that a loaded program computes what a compiled one does, and that a
damaged file is compiled again."""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sags_brax import compile_cache


@pytest.fixture
def executables(monkeypatch, tmp_path):
    """Our executables on, in a fresh directory (JAX's cache setting restored after)."""
    before = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv("SAGS_BRAX_COMPILE_CACHE", "1")
    monkeypatch.setenv("SAGS_BRAX_EXECUTABLES", "1")
    assert compile_cache.enable(str(tmp_path)) == str(tmp_path)
    yield tmp_path / "executables"
    compile_cache.disable_executables()
    jax.config.update("jax_compilation_cache_dir", before)


def _counting(traces):
    def f(x, y, n):
        traces.append(1)
        return {"s": jnp.sum(x * y) * n, "x": x + 1}
    return f


def test_a_program_is_kept_then_loaded_without_tracing(executables):
    traces = []
    args = (jnp.arange(6.0).reshape(2, 3), jnp.full((2, 3), 0.5))
    first = compile_cache.compiled(_counting(traces), args, "probe", {"a": 1}, static={"n": 3})
    files = os.listdir(executables)
    assert len(traces) == 1 and len(files) == 1 and files[0].startswith("probe-")
    # a new function of the same program, as in a new process: loaded, not traced
    second = compile_cache.compiled(_counting(traces), args, "probe", {"a": 1},
                                    static={"n": 3})
    assert len(traces) == 1
    a, b = first(*args), second(*args)
    assert float(a["s"]) == float(b["s"]) == 3 * 0.5 * 15
    np.testing.assert_array_equal(a["x"], b["x"])
    # another static value, other parts, other shapes: other programs
    compile_cache.compiled(_counting(traces), args, "probe", {"a": 1}, static={"n": 4})
    compile_cache.compiled(_counting(traces), args, "probe", {"a": 2}, static={"n": 3})
    compile_cache.compiled(_counting(traces), (args[0][:1], args[1][:1]), "probe", {"a": 1},
                           static={"n": 3})
    assert len(traces) == 4 and len(os.listdir(executables)) == 4


def test_the_key_follows_the_classes_source(tmp_path, monkeypatch):
    args = (jnp.zeros(3),)
    src = tmp_path / "probe_env.py"
    src.write_text("class ProbeEnv:\n    k = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import probe_env

    key1 = compile_cache.program_key("step", {}, args, (probe_env.ProbeEnv,))
    assert key1 == compile_cache.program_key("step", {}, args, (probe_env.ProbeEnv,))
    src.write_text("class ProbeEnv:\n    k = 2\n")  # the env's code changed
    assert compile_cache.program_key("step", {}, args, (probe_env.ProbeEnv,)) != key1
    assert compile_cache.program_key("step", {}, (jnp.zeros(3, jnp.int32),),
                                     (probe_env.ProbeEnv,)) != key1
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=true")
    assert compile_cache.program_key("step", {}, args, (probe_env.ProbeEnv,)) != key1


def test_a_damaged_or_lost_file_is_compiled_again(executables):
    traces = []
    args = (jnp.ones(4), jnp.ones(4))

    def probe():
        return compile_cache.compiled(_counting(traces), args, "probe", {}, static={"n": 1})

    probe()
    (path,) = [executables / f for f in os.listdir(executables)]
    path.write_bytes(b"not a program")
    assert float(probe()(*args)["s"]) == 4.0 and len(traces) == 2
    # the damaged file is gone, and nothing replaced it: that compile came from JAX's
    # cache, whose executables do not serialise whole (a copy fails to run: "Function
    # ... not found"); without the file the next call compiles and runs again
    assert not path.exists()
    assert float(probe()(*args)["s"]) == 4.0 and len(traces) == 3 and not path.exists()


def test_off_it_is_the_jitted_function(monkeypatch, tmp_path):
    before = jax.config.jax_compilation_cache_dir
    monkeypatch.setenv("SAGS_BRAX_EXECUTABLES", "0")
    try:
        compile_cache.enable(str(tmp_path))
        traces = []
        f = compile_cache.compiled(_counting(traces), (jnp.ones(2), jnp.ones(2)), "probe", {},
                                   static={"n": 1})
        assert not traces  # compiled at the first call, as any jit
        assert float(f(jnp.ones(2), jnp.ones(2))["s"]) == 2.0 and len(traces) == 1
        assert not (tmp_path / "executables").exists()
    finally:
        compile_cache.disable_executables()
        jax.config.update("jax_compilation_cache_dir", before)


def test_a_run_and_its_eval_are_the_same_loaded_as_compiled(executables, tmp_path):
    """Train and evaluate a tiny run three times: executables off, on (compiled and kept),
    on again (loaded, nothing traced). The metrics and the eval agree exactly."""
    import sags_brax
    from sags_brax import batched
    from tests.conftest import tiny_config

    cfg = tiny_config(iterations=2)
    runs = []
    for k, on in enumerate((False, True, True)):
        if on:
            compile_cache.enable(str(executables.parent))
        else:
            compile_cache.disable_executables()
        batched._CACHE.clear()  # as in a new process
        out = str(tmp_path / f"r{k}")
        agent = sags_brax.train(cfg, out=out, progress=False)
        with open(os.path.join(out, "metrics.jsonl")) as fh:
            metrics = [json.loads(line) for line in fh]
        traces = sum(kk.traces.total() for kk in batched._CACHE.values())
        runs.append(([{k_: v for k_, v in m.items() if k_ != "wall_time"} for m in metrics],
                     {k_: v for k_, v in agent.eval.items() if k_ != "train_wall_time"},
                     traces))
    names = sorted(os.listdir(executables))
    assert any(n.startswith("init-") for n in names) and any(n.startswith("step-") for n in names)
    assert any(n.startswith("eval-plans-") for n in names)
    assert runs[0][0] == runs[1][0] == runs[2][0]
    assert runs[0][1] == runs[1][1] == runs[2][1]
    assert runs[1][2] > 0 and runs[2][2] == 0  # the third run traced no eval kernel


def test_a_resumed_run_with_loaded_programs_is_the_straight_run(executables, tmp_path):
    import sags_brax
    from tests.conftest import tiny_config

    def metrics(out):
        with open(os.path.join(out, "metrics.jsonl")) as fh:
            return [{k: v for k, v in json.loads(line).items() if k != "wall_time"}
                    for line in fh]

    cfg = tiny_config(iterations=3)
    straight, part = str(tmp_path / "straight"), str(tmp_path / "part")
    sags_brax.train(cfg, out=straight, progress=False, evaluate_at_end=False)
    sags_brax.train(cfg.replace(iterations=2), out=part, progress=False,
                    evaluate_at_end=False)
    sags_brax.train(None, out=part, resume=True, iterations=3, progress=False,
                    evaluate_at_end=False)
    assert metrics(part) == metrics(straight)


def test_the_programs_do_not_read_what_their_key_leaves_out():
    """The runner keys a run's programs on its config but for ``RUN_ONLY`` and the seed
    (an argument of init): the lowered init and step are the same text without them."""
    from sags_brax.runner import RUN_ONLY
    from sags_brax.train import make_train
    from tests.conftest import tiny_config

    other = {"iterations": 9, "stop_every": 0, "checkpoint_every": 4, "keep_checkpoints": 1}
    key = jax.random.PRNGKey(0)
    texts = []
    for cfg in (tiny_config(), tiny_config(seed=5, **{k: other[k] for k in RUN_ONLY})):
        init, step = make_train(cfg)
        texts.append((jax.jit(init).lower(key).as_text(),
                      jax.jit(step).lower(jax.eval_shape(init, key)).as_text()))
    assert texts[0] == texts[1]


def test_a_program_loads_onto_its_device_among_several(tmp_path):
    """With two host devices a loaded program still runs on the one it was compiled for
    (``deserialize_and_load`` would take all devices): two fresh processes, the second
    loads what the first kept."""
    import subprocess
    import sys

    code = (
        "import jax, jax.numpy as jnp\n"
        "from sags_brax import compile_cache\n"
        f"compile_cache.enable({str(tmp_path)!r})\n"
        "traces = []\n"
        "def f(x):\n"
        "    traces.append(1)\n"
        "    return jnp.cumsum(x) * 2\n"
        "p = compile_cache.compiled(f, (jnp.arange(4.0),), 'probe', {})\n"
        "print(len(jax.devices()), len(traces), p(jnp.arange(4.0)).tolist())\n")
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
           "SAGS_BRAX_EXECUTABLES": "1", "TF_CPP_MIN_LOG_LEVEL": "3"}
    outs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=120) for _ in range(2)]
    for r in outs:
        assert r.returncode == 0, r.stderr[-2000:]
    assert outs[0].stdout.split() == ["2", "1", "[0.0,", "2.0,", "6.0,", "12.0]"]
    assert outs[1].stdout.split() == ["2", "0", "[0.0,", "2.0,", "6.0,", "12.0]"]  # loaded


def test_which_envs_are_kept_and_what_their_key_reads():
    import brax.envs.ant

    import sags_brax
    from sags_brax.envs.amoeba import Amoeba
    from sags_brax.envs.suite import SuiteEnv

    assert compile_cache.env_classes(sags_brax.make("amoeba")) == (Amoeba,)
    assert compile_cache.env_classes(sags_brax.make("ant")) == (SuiteEnv, brax.envs.ant.Ant)
    # only pure-jnp envs' programs are kept (a kept MJX step crashed when loaded)
    assert compile_cache.keeps(sags_brax.make("amoeba"))
    assert not compile_cache.keeps(sags_brax.make("ant"))
    assert not compile_cache.keeps(sags_brax.make("planar"))


def test_a_numpy_argument_keys_as_on_the_default_device():
    """jit puts a numpy argument on the default device, and a compiled program takes it:
    the same key (a host copy of the initial networks and device arrays share kernels)."""
    host = np.zeros(3, np.float32)
    assert compile_cache.placement(host) == compile_cache.placement(jnp.asarray(host))
    assert compile_cache.program_key("p", {}, (host,)) == \
        compile_cache.program_key("p", {}, (jnp.asarray(host),))

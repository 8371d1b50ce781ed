"""Config validation: every bad value names the field, the value and what is allowed."""

import dataclasses
import json

import pytest

from sags_brax.config import Config, ConfigError, author_config, from_dict, parse_override


@pytest.mark.parametrize("changes, message", [
    (dict(skills=0), r"skills: 0 is out of range; allowed: \[1, 64\]"),
    (dict(skills=10**6), r"skills: 1000000 is out of range"),
    (dict(lr=-1e-3), r"lr: -0.001 is out of range; allowed: \(0.0, 1.0\]"),
    (dict(encoder_lr=0.0), r"encoder_lr: 0.0 is out of range"),
    (dict(discount=1.0), r"discount: 1.0 is out of range; allowed: \[0.0, 1.0\)"),
    (dict(attention="gauss"), r"attention: 'gauss' is not allowed; allowed: exp, uniform"),
    (dict(env="pong"), r"env: unknown env 'pong'; allowed: amoeba, planar"),
    (dict(skills="8"), r"skills: expected an integer, got '8'"),
    (dict(relabel=1), r"relabel: expected true or false, got 1"),
    (dict(alpha=float("nan")), r"alpha: expected a finite number, got nan"),
    (dict(buffer_size=100), r"buffer_size: 100 is smaller than one iteration"),
    (dict(lambda_l=-0.5), r"lambda_l: -0.5 is out of range; allowed: \[0.0, 1000000.0\]"),
    (dict(lambda_l="2"), r"lambda_l: expected a number, got '2'"),
])
def test_bad_values_are_named(changes, message):
    with pytest.raises(ConfigError, match=message):
        Config(**changes)


def test_presets_apply_over_env_defaults_and_bad_ones_are_named():
    gpu = Config.for_env("ant", preset="gpu", seed=3)
    assert (gpu.num_envs, gpu.q_updates, gpu.batch_size, gpu.seed) == (256, 8192, 512, 3)
    assert gpu.hidden_size == Config.for_env("ant").hidden_size == 128  # the env's default
    # the GPU keeps the CPU default's update-to-data ratio: one update per 6.25 env steps
    cpu = Config.for_env("ant")
    assert gpu.num_envs * gpu.episode_length / gpu.q_updates == \
        cpu.num_envs * cpu.episode_length / cpu.q_updates == 6.25
    assert Config.for_env("ant", preset="gpu", num_envs=8).num_envs == 8  # changes win
    with pytest.raises(ConfigError, match="preset: ant has no preset 'tpu'; allowed: gpu"):
        Config.for_env("ant", preset="tpu")
    with pytest.raises(ConfigError, match="preset: amoeba has no preset 'gpu'; allowed: none"):
        Config.for_env("amoeba", preset="gpu")


def test_config_is_frozen_and_round_trips():
    cfg = Config(skills=2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.skills = 3
    again = from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg and cfg.replace(seed=3).seed == 3
    assert author_config().batch_size == 32


def test_unknown_keys_and_overrides():
    with pytest.raises(ConfigError, match=r"unknown config keys \['skils'\]"):
        from_dict({"skils": 3})
    assert parse_override("lr=0.01") == ("lr", 0.01)
    assert parse_override("relabel=false") == ("relabel", False)
    with pytest.raises(ConfigError, match="skills: expected int, got 'x'"):
        parse_override("skills=x")
    with pytest.raises(ConfigError, match="expects key=value"):
        parse_override("skills")
    assert set(Config.help()) == set(Config().to_dict())


def test_lambda_l_unset_scales_with_skills():
    """Unset lambda_L is sqrt(8 / n): 1 at 8 skills, 2 at 2, 0.5 at 32; a set value wins
    and survives a round trip and a change of skills."""
    assert Config().lambda_l is None
    assert [Config(skills=n).lambda_l_value for n in (8, 2, 32)] == [1.0, 2.0, 0.5]
    set_ = Config(skills=2, lambda_l=0.3)
    assert set_.lambda_l_value == 0.3 and set_.replace(skills=8).lambda_l_value == 0.3
    assert Config().replace(skills=2).lambda_l_value == 2.0
    assert from_dict(json.loads(json.dumps(Config(skills=2).to_dict()))).lambda_l_value == 2.0
    assert author_config().lambda_l_value == 1.0
    assert parse_override("lambda_l=auto") == ("lambda_l", None)
    assert parse_override("lambda_l=1.5") == ("lambda_l", 1.5)
    with pytest.raises(ConfigError, match=r"lambda_l: expected float, got 'big'"):
        parse_override("lambda_l=big")


def test_unset_iterations_follow_the_measured_schedule():
    from sags_brax.commands.reproduce import REPRODUCE_ITERATIONS
    from sags_brax.config import Config, resolved_schedule

    assert Config().iterations == resolved_schedule("amoeba", 8, "sags")["iterations"] == 50
    assert Config(skills=2).iterations == Config.for_env("amoeba", skills=2).iterations == 250
    assert Config.for_env("planar").iterations == 250
    assert Config(iterations=7).iterations == 7
    assert Config().to_dict()["iterations"] == 50  # run directories hold the number
    assert REPRODUCE_ITERATIONS == 250  # results/REPORT.md's schedule


def test_unset_q_updates_follow_the_measured_number():
    from sags_brax.commands.reproduce import report_fields
    from sags_brax.config import Config

    assert Config().q_updates == 100 and Config().to_dict()["q_updates"] == 100
    assert Config(skills=2).q_updates == Config.for_env("planar").q_updates == 200
    assert Config.for_env("amoeba", skills=2).q_updates == 200
    assert Config(q_updates=7).q_updates == 7 and Config(q_updates=0).q_updates == 0
    assert Config.for_env("ant").q_updates == 2048  # the suite's own default
    # results/REPORT.md's runs keep 250 iterations of 200 updates at every skill count
    cfg = Config.for_env("amoeba", **{k: v for k, v in report_fields("amoeba").items()
                                      if k != "env"})
    assert (cfg.iterations, cfg.q_updates, cfg.stop_every) == (250, 200, 0)
    assert cfg.replace(skills=2).q_updates == 200
    assert report_fields("amoeba", overrides={"q_updates": 9})["q_updates"] == 9
    assert "q_updates" not in report_fields("ant")  # the suite's 512 stands

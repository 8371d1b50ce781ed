"""What the commands share: their argument checks and parsers, each error one line."""

from __future__ import annotations

import json
import os

from sags_brax import envs
from sags_brax.errors import InputError
from sags_brax.planning import ATTENTION_RULES, ON_ARRIVAL, check_value


class UsageError(InputError):
    """A command-line argument has a bad value; the message names it and what is allowed."""


def check_count(flag: str, value: int, lo: int = 1) -> int:
    """An integer flag that must be >= ``lo``, else a ``UsageError`` naming it."""
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise UsageError(f"{flag} {value!r} is out of range; allowed: an integer >= {lo}")
    return value


def check_flags(**flags) -> None:
    """Flags of a rollout or plan request, each ``kind=(flag, value)`` (kinds as
    ``planning.ALLOWED``: ``steps``, ``alpha``, ``radius``, ``approach``, ``rule``), by the
    Python API's own checks (``planning.check_value``); a value of None was not given."""
    for kind, (flag, value) in flags.items():
        if value is not None:
            check_value(kind, value, flag, UsageError)


def parse_point(text: str, what: str = "goal", spec=None) -> list[float]:
    """A point of an env's position plane from ``"x,y"`` (``"x"`` for a 1-D plane), for
    ``plan`` and ``render`` alike: comma-separated numbers, as many as ``spec``'s position
    axes once the run's spec is known (the commands parse before loading, for the syntax,
    and again after); else a one-line ``UsageError``. The spec checks the bounds."""
    parts = text.replace(" ", "").split(",")
    try:
        point = [float(p) for p in parts] if all(parts) else None
    except ValueError:
        point = None
    if point is None:
        raise UsageError(f"malformed {what} {text!r}: expected comma-separated numbers, one "
                         "per position axis (e.g. 0.5,-0.3)")
    size = None if spec is None else spec.position_size
    if size is not None and len(point) != size:
        raise UsageError(f"malformed {what} {text!r}: expected {','.join(spec.position_names)}"
                         f" ({size} number{'s' if size > 1 else ''}) for {spec.name}")
    return point


def parse_waypoints(text: str, spec=None) -> list[list[float]]:
    """Waypoints ``"P P ..."`` (or ``;``-separated), each a ``parse_point``, all of one
    size."""
    items = text.replace(";", " ").split()
    if not items:
        raise UsageError(f"malformed waypoints {text!r}: expected \"x,y x,y ...\"")
    pts = [parse_point(t, "waypoint", spec) for t in items]
    for t, pt in zip(items, pts, strict=True):
        if len(pt) != len(pts[0]):
            raise UsageError(f"malformed waypoint {t!r}: expected {len(pts[0])} numbers like "
                             f"{items[0]!r}")
    return pts


def parse_vector(text: str, what: str):
    try:
        return [float(p) for p in text.replace(" ", "").split(",")]
    except ValueError:
        raise UsageError(f"malformed {what} {text!r}: expected comma-separated numbers") \
            from None


def jax_started() -> bool:
    """Whether JAX has started its backends (then ``XLA_FLAGS`` no longer counts). JAX has
    no public way to ask, so this reads the private ``jax._src.xla_bridge``, here alone;
    ``tests/test_suite.py`` fails loudly if it moves."""
    from jax._src import xla_bridge

    started = getattr(xla_bridge, "backends_are_initialized", None)
    if started is None:
        raise RuntimeError("jax._src.xla_bridge.backends_are_initialized is gone: this JAX "
                           "moved it; sags_brax.commands.args.jax_started must ask elsewhere")
    return bool(started())


def split_cores() -> None:
    """Before JAX starts: one XLA host device per core (docs/runs.md, "Devices": a CPU
    device runs on about one core), unless ``XLA_FLAGS`` already sets a count. A no-op off
    CPU."""
    flags = os.environ.get("XLA_FLAGS", "")
    if jax_started():
        return  # too late (main() called in a process that already used JAX)
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " --xla_force_host_platform_device_count="
                                   f"{os.cpu_count() or 1}").strip()


def print_eval(ev) -> None:
    """An eval as one JSON line on stdout (its protocol left out)."""
    if ev:
        print(json.dumps({k: v for k, v in ev.items() if k != "protocol"}))


def add_plan_flags(parser, alpha: float | None = None) -> None:
    """``--radius``, ``--alpha`` and ``--rule``, as ``plan`` and ``render`` take them, each
    defaulting to the env's eval protocol (``--alpha`` to ``alpha`` where given)."""
    parser.add_argument("--radius", type=float, default=None, help="arrival radius of "
                        "goals and waypoints (default the env's protocol: "
                        f"{envs.protocol_values('radius')})")
    default = (f"default {alpha:g}" if alpha is not None else
               f"default the env's protocol: {envs.protocol_values('plan_alpha')}")
    parser.add_argument("--alpha", type=float, default=alpha, help="acting temperature "
                        f"(0: greedy; {default})")
    parser.add_argument("--rule", default=None, help="attention rule for planning: "
                        f"{', '.join(ATTENTION_RULES)} (default the env's protocol: "
                        f"{envs.protocol_values('rule')})")


def add_arrival_flags(parser) -> None:
    """``--on-arrival`` and ``--approach``, what the planner does near the last goal
    (``eval`` and ``plan``; both default to the env's eval protocol)."""
    parser.add_argument("--on-arrival", choices=ON_ARRIVAL, default=None,
                        help="after the last goal: plan on to it (plan) or, as Algorithm "
                        "2's while-not-arrived, give the env's rest action while within the "
                        "radius (stop); default the env's protocol: "
                        f"{envs.protocol_values('on_arrival')}")
    parser.add_argument("--approach", type=float, default=None, metavar="G",
                        help="rest on the way in whenever the last step moved more than G "
                        "times the distance left (0: off; default the env's protocol: "
                        f"{envs.protocol_values('approach')})")

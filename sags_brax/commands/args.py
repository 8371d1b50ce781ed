"""What the commands share: their argument checks and parsers, each error one line."""

from __future__ import annotations

import math
import os

from sags_brax.errors import InputError
from sags_brax.planning import ATTENTION_RULES


class UsageError(InputError):
    """A command-line argument has a bad value; the message names it and what is allowed."""


def check_count(flag: str, value: int, lo: int = 1) -> int:
    """An integer flag that must be >= ``lo``, else a ``UsageError`` naming it."""
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise UsageError(f"{flag} {value!r} is out of range; allowed: an integer >= {lo}")
    return value


def check_number(flag: str, value: float, *, positive: bool = False) -> float:
    """A finite number flag, ``>= 0`` (or ``> 0`` with ``positive``), else a
    ``UsageError`` naming it."""
    ok = math.isfinite(value) and (value > 0 if positive else value >= 0)
    if not ok:
        allowed = "a finite number > 0" if positive else "a finite number >= 0"
        raise UsageError(f"{flag} {value!r} is out of range; allowed: {allowed}")
    return value


def parse_point(text: str, what: str = "goal"):
    """A point of an env's position plane, ``x,y`` (``x`` for 1-D envs): comma-separated
    numbers; the env's spec checks their count and bounds once the run is loaded."""
    parts = text.replace(" ", "").split(",")
    try:
        if not parts or not all(parts):
            raise ValueError
        return [float(p) for p in parts]
    except ValueError:
        raise UsageError(f"malformed {what} {text!r}: expected comma-separated numbers, one "
                         "per position axis (e.g. 0.5,-0.3)") from None



def parse_waypoints(text: str):
    items = text.replace(";", " ").split()
    if not items:
        raise UsageError(f"malformed waypoints {text!r}: expected \"x,y x,y ...\"")
    pts = [parse_point(t, "waypoint") for t in items]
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


def check_rule(rule: str) -> str:
    if rule not in ATTENTION_RULES:
        raise UsageError(f"unknown attention rule {rule!r}; allowed: "
                         f"{', '.join(ATTENTION_RULES)}")
    return rule


def split_cores() -> None:
    """Before JAX starts: one XLA host device per core (DESIGN.md: a CPU device runs on
    about one core), unless ``XLA_FLAGS`` already sets a count. A no-op off CPU."""
    from jax._src import xla_bridge  # no public way to ask whether JAX has started

    flags = os.environ.get("XLA_FLAGS", "")
    if xla_bridge.backends_are_initialized():
        return  # too late (main() called in a process that already used JAX)
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " --xla_force_host_platform_device_count="
                                   f"{os.cpu_count() or 1}").strip()

"""The paper's claims about its figures, each with its measurement and a verdict, from the
results of ``sags-brax reproduce`` (``sags_brax.commands.reproduce``).

``claims(res)`` grades each claim by one rule (``Claim.grade``, its thresholds below and
written into the report next to each verdict) applied twice: to the per-seed records of
the trained runs in ``res["runs"][str(n)]`` and to the untrained agent of that n in
``res["untrained"][str(n)]`` (the same measurements on the agent as initialised). A claim
the untrained agent passes too is "not shown", whatever the trained runs score: passing
it needs no training. A claim with no untrained measurement (training's convergence) keeps
the trained verdict and says so.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sags_brax import envs
from sags_brax.stats import mean_std

ONE = "{:.1f}"

# Verdict thresholds: written into the report next to each verdict.
ORTHOGONAL_DEG = (75.0, 60.0)          # mean gradient angle >= supported, >= partly
ALIGN_DEG = (30.0, 45.0)               # skill vs gradient angle <= supported, <= partly
COMPOSE = ((0.9, 15.0), (0.75, 30.0))  # (monotone >=, error <=): supported, partly
COVERAGE = (0.75, 0.5)                 # coverage >= supported, >= partly
PLAN_HIT_END = ((0.9, 0.8), (0.6, 0.4))  # (goal_hit >=, goal_end >=)
WAYPOINTS = (0.8, 0.5)
DUP_DEG = 10.0                         # two skills' lines closer than this: near-duplicate
PLATEAU = 0.01                         # |change of log q| over the last 10% of training
DISTINCT = 4                           # distinct directions of 8 for "mostly different"
SWEEP_BEST, SWEEP_POOR = 0.02, 0.05    # alpha 0.01 within this of the best; 0.25 this below

PASSES = ("supported", "converged")    # a verdict that passes its claim's rule
PARTLY = "partly supported"
NOT_SHOWN = "not shown"
NO_UNTRAINED = "no untrained reference"


# ---------------------------------------------------------------- measuring records
def _vals(records, fn) -> list[float]:
    """``fn`` of each record (the trained runs, or ``[untrained]``), the finite ones."""
    out = []
    for r in records:
        try:
            v = fn(r)
        except (KeyError, TypeError, IndexError):
            continue
        if v is not None and math.isfinite(v):
            out.append(float(v))
    return out


def _mean(records, fn) -> float:
    v = _vals(records, fn)
    return float(np.mean(v)) if v else float("nan")


def _ms(vals, fmt="{:.2f}") -> str:
    """``mean ± std (seeds: ...)``; one value as it is (the untrained agent's, say)."""
    if not vals:
        return "n/a"
    if len(vals) == 1:
        return fmt.format(vals[0])
    m, s = mean_std(vals)
    per = ", ".join(fmt.format(v) for v in vals)
    return f"{fmt.format(m)} ± {fmt.format(s)} (seeds: {per})"


def _show(records, fn, fmt="{:.2f}") -> str:
    return _ms(_vals(records, fn), fmt)


def _most(records, fn, ok) -> bool:
    """``ok`` holds for more than half of the records that have ``fn``."""
    v = _vals(records, fn)
    return bool(v) and sum(bool(ok(x)) for x in v) * 2 > len(v)


def _grade(ok: bool, partly: bool) -> str:
    return "supported" if ok else (PARTLY if partly else "NOT supported")


def _pair01(r):
    cs = [c for c in r["geometry"]["composition"]["cases"]
          if c["i"] == 0 and c["j"] == 1 and not c["ambiguous"]]
    if not cs:
        return float("nan"), float("nan")
    return (float(np.mean([c["monotone_fraction"] for c in cs])),
            float(np.mean([c["mean_error_deg"] for c in cs])))


# What the rules read from one record (a trained run's, or the untrained agent's).
CHANGE = lambda r: r["log_q_trend"]["change"]
GRAD = lambda r: r["geometry"]["gradient_angle"]["mean_deg"]
ALIGN = lambda r: r["geometry"]["alignment"]["mean_deg"]
MONO = lambda r: r["geometry"]["composition"]["monotone_fraction"]
ERR = lambda r: r["geometry"]["composition"]["mean_error_deg"]
COVER = lambda r: r["eval"]["coverage"]
DUPS = lambda r: len(r["geometry"]["direction_similarity"]["near_duplicates"])
DIRS = lambda r: r["geometry"]["direction_similarity"]["distinct_directions"]
HIT = lambda r: r["eval"]["goal_hit"]
END = lambda r: r["eval"]["goal_end"]
TOURS = lambda r: r["eval"]["waypoint_done"]
ALPHAS = ("0", "0.01", "0.25")


def _sweep(a: str, k: str):
    return lambda r: r["sweep"][a][k]


# ------------------------------------------------------------------------ the rules
def converged(records) -> str:
    tr = _vals(records, CHANGE)
    ok = bool(tr) and all(abs(v) < PLATEAU for v in tr)
    return "converged" if ok else "NOT converged (log q still moving)"


def orthogonal(records) -> str:
    m = _mean(records, GRAD)
    return _grade(m >= ORTHOGONAL_DEG[0], m >= ORTHOGONAL_DEG[1])


def aligned(records) -> str:
    m = _mean(records, ALIGN)
    return _grade(m <= ALIGN_DEG[0], m <= ALIGN_DEG[1])


def composes(records) -> str:
    mm, me = _mean(records, MONO), _mean(records, ERR)
    return _grade(mm >= COMPOSE[0][0] and me <= COMPOSE[0][1],
                  mm >= COMPOSE[1][0] and me <= COMPOSE[1][1])


def covers(records) -> str:
    m = _mean(records, COVER)
    return _grade(m >= COVERAGE[0], m >= COVERAGE[1])


def duplicates(records) -> str:
    return "supported" if _most(records, DUPS, lambda d: d >= 1) else "NOT supported"


def distinct(records) -> str:
    return "supported" if _most(records, DIRS, lambda d: d >= DISTINCT) else "NOT supported"


def plans(records) -> str:
    mh, me = _mean(records, HIT), _mean(records, END)
    return _grade(mh >= PLAN_HIT_END[0][0] and me >= PLAN_HIT_END[0][1],
                  mh >= PLAN_HIT_END[1][0] and me >= PLAN_HIT_END[1][1])


def sweep_order(records) -> str:
    hit = {a: _mean(records, _sweep(a, "goal_hit")) for a in ALPHAS}
    best = hit["0.01"] >= max(hit["0"], hit["0.25"]) - SWEEP_BEST
    poor = hit["0.25"] <= hit["0.01"] - SWEEP_POOR
    return _grade(best and poor, best or poor)


def waypoints(records) -> str:
    m = _mean(records, TOURS)
    return _grade(m >= WAYPOINTS[0], m >= WAYPOINTS[1])


@dataclass(frozen=True)
class Claim:
    """One claim of the paper about skill count ``n``: ``grade(records)`` is its rule
    (records: the trained runs, or ``[untrained]``), ``measure(records)`` the full
    measurement of the trained runs, ``brief(records)`` the untrained agent's numbers;
    ``no_untrained``: why the untrained agent cannot be measured this way (None: it
    can)."""

    figure: str
    n: int
    claim: str
    rule: str
    grade: Callable[[list], str]
    measure: Callable[[list], str]
    brief: Callable[[list], str] | None = None
    no_untrained: str | None = None


def _cells(records) -> str:
    """The arena's cells, from the coverage's fraction and count (``coverage_cells``)."""
    ev = next((r["eval"] for r in records if r["eval"].get("coverage")), None)
    if ev is None or "coverage_cells" not in ev:
        return "cells"
    return f"{ev['coverage_cells'] / ev['coverage']:.0f} cells"


def _straight(records) -> str:
    """How many steps a straight line needs to the eval's goals, where the env knows
    (``goal_steps_straight``)."""
    got = [r["eval"].get("goal_steps_straight") for r in records]
    got = [g for g in got if g is not None]
    return f" (a straight line needs about {np.mean(got):.0f})" if got else ""


def _claims_of(res: dict) -> list[Claim]:
    out = []
    ns = sorted(int(k) for k in res["runs"])
    p = envs.info(res["config"]["env"]).protocol  # the eval's protocol
    for n in ns:
        out.append(Claim(
            f"training, n = {n}", n, "trained until the average log q converged",
            f"converged if |change| < {PLATEAU} in every seed", converged,
            lambda rs: (f"log q over the last 10% of iterations "
                        f"{_show(rs, lambda r: r['log_q_trend']['final'], '{:.3f}')}; change "
                        f"from the 10% before {_show(rs, CHANGE, '{:+.4f}')}"),
            no_untrained="an untrained agent has no training curve"))
    if 2 in ns:
        out.append(Claim(
            "Fig. 1", 2, "n = 2: the gradients of the two skills are orthogonal",
            f"supported if the mean >= {ORTHOGONAL_DEG[0]:g}°, partly if >= "
            f"{ORTHOGONAL_DEG[1]:g}° (90° = orthogonal)", orthogonal,
            lambda rs: (
                f"mean angle between the lines of grad L0 and grad L1 over a 21 x 21 grid "
                f"{_show(rs, GRAD, ONE)}°; in the interior (|x|, |y| <= 0.7) "
                + _show(rs, lambda r: r["geometry"]["gradient_angle_interior"]["mean_deg"],
                        ONE)
                + "°; between the two skills' mean gradient directions "
                + _show(rs, lambda r: r["geometry"]["mean_direction_angle_deg"], ONE) + "°"),
            lambda rs: f"mean angle {_show(rs, GRAD, ONE)}°"))
    for n, fig in ((2, "Fig. 2"), (8, "Figs. 2, 8 (n = 8)")):
        if n in ns:
            out.append(Claim(
                fig, n, f"n = {n}: skills line up with the gradients of the latent field",
                f"supported if <= {ALIGN_DEG[0]:g}°, partly if <= {ALIGN_DEG[1]:g}°",
                aligned,
                lambda rs: (f"angle between the displacement of w = ±e_i (50 greedy steps) "
                            f"and ± the mean gradient direction of L_i: "
                            f"{_show(rs, ALIGN, ONE)}° (90° = chance)"),
                lambda rs: f"{_show(rs, ALIGN, ONE)}°"))
    for n, fig, what in ((2, "Fig. 3", "all sign choices of the two skills"),
                         (8, "Fig. 5", "all pairs and sign choices")):
        if n in ns:
            out.append(Claim(
                fig, n, f"n = {n}: skills combine in a semantically meaningful way, "
                "direction being interpolated as attention is",
                f"supported if monotone >= {COMPOSE[0][0]:g} and error <= "
                f"{COMPOSE[0][1]:g}°, partly if >= {COMPOSE[1][0]:g} and <= "
                f"{COMPOSE[1][1]:g}°", composes,
                lambda rs, n=n, what=what: _composition_text(rs, n, what),
                lambda rs: (f"monotone {_show(rs, MONO)}, error {_show(rs, ERR, ONE)}°")))
    if 8 not in ns:
        return out
    out.append(Claim(
        "Fig. 4", 8, "n = 8: 64 random skills visit almost every part of the state space",
        f"supported if >= {COVERAGE[0]:g}, partly if >= {COVERAGE[1]:g}", covers,
        lambda rs: f"coverage of the {_cells(rs)} {_show(rs, COVER)}",
        lambda rs: f"coverage {_show(rs, COVER)}"))
    out.append(Claim(
        "Fig. 8", 8, "n = 8: some of the skills converged to being nearly identical",
        f"supported if a pair within {DUP_DEG:g}° exists in most seeds", duplicates,
        lambda rs: (
            f"pairs of skills whose mean gradient lines are within {DUP_DEG:g}°: "
            f"{_show(rs, DUPS, '{:.0f}')}; smallest angle between two skills "
            + _show(rs, lambda r: r["geometry"]["direction_similarity"]["min_line_angle_deg"],
                    ONE)
            + "° (8 lines in the plane always have a pair within 180/8 = 22.5°); max |corr| "
            f"of two latent fields {_show(rs, lambda r: r['geometry']['field_correlation_max'])}"),
        lambda rs: f"{_show(rs, DUPS, '{:.0f}')} pairs"))
    out.append(Claim(
        "Fig. 8", 8, "n = 8: the gradients of the skills point in mostly different "
        "directions", f"supported if at least {DISTINCT} of 8 distinct directions in most "
        "seeds", distinct,
        lambda rs: (f"distinct directions (lines > {DUP_DEG:g}° apart) among the 8 skills: "
                    f"{_show(rs, DIRS, '{:.0f}')}"),
        lambda rs: f"{_show(rs, DIRS, '{:.0f}')} distinct directions"))
    out.append(Claim(
        "Fig. 6", 8, "n = 8: in-the-loop planning moves to the target and stops there",
        f"supported if hit >= {PLAN_HIT_END[0][0]:g} and end >= {PLAN_HIT_END[0][1]:g}, "
        f"partly if >= {PLAN_HIT_END[1][0]:g} and >= {PLAN_HIT_END[1][1]:g}", plans,
        lambda rs: (f"{p.goals} random goals, {p.goal_steps} steps, alpha {p.plan_alpha:g}: "
                    f"reached {_show(rs, HIT)}, there at the end {_show(rs, END)}; steps to "
                    f"arrive {_show(rs, lambda r: r['eval']['goal_steps'], '{:.0f}')}"
                    + _straight(rs)),
        lambda rs: f"reached {_show(rs, HIT)}, there at the end {_show(rs, END)}"))
    out.append(Claim(
        "Fig. 6", 8, "alpha = 0.01 plans best; the training alpha = 0.25 does poorly; "
        "greedy does better than 0.25 but can get stuck",
        f"supported if 0.01 is within {SWEEP_BEST:g} of the best hit rate and 0.25 is at "
        f"least {SWEEP_POOR:g} below it; partly if one holds", sweep_order,
        lambda rs: "100 random goals (not the eval's), 400 steps: " + "; ".join(
            f"alpha {a}: hit {_show(rs, _sweep(a, 'goal_hit'))}, end "
            f"{_show(rs, _sweep(a, 'goal_end'))}" for a in ALPHAS),
        lambda rs: "hit " + ", ".join(f"{_show(rs, _sweep(a, 'goal_hit'))} (alpha {a})"
                                      for a in ALPHAS)))
    out.append(Claim(
        "Fig. 7", 8, "n = 8: the agent follows a path of waypoints: skills are not bound "
        "to the start state", f"supported if >= {WAYPOINTS[0]:g}, partly if >= "
        f"{WAYPOINTS[1]:g}", waypoints,
        lambda rs: (f"tours of {p.tour_waypoints} random waypoints completed in "
                    f"{p.tour_steps} steps: {_show(rs, TOURS)}"),
        lambda rs: f"tours completed {_show(rs, TOURS)}"))
    return out


def _composition_text(rs, n: int, what: str) -> str:
    scored = lambda r: r["geometry"]["composition"]["scored"] / max(
        1, r["geometry"]["composition"]["scored"] + r["geometry"]["composition"]["ambiguous"])
    text = (f"interpolating attention (11 steps, greedy, 50 steps, {what}): fraction of "
            f"steps whose heading turns monotonically {_show(rs, MONO)}, mean error against "
            f"the linear arc {_show(rs, ERR, ONE)}° (scored: interpolations whose endpoint "
            f"headings are 20° to 170° apart, {_show(rs, scored)} of them)")
    if n > 2:
        p = [v for v in (_pair01(r) for r in rs) if math.isfinite(v[0])]
        if p:
            text += (f"; first two skills only (the paper's Fig. 5): monotone "
                     f"{_ms([a for a, _ in p])}, error {_ms([b for _, b in p], ONE)}°")
    return text


def verdict(trained: str, untrained: str | None) -> str:
    """A claim's verdict from the trained runs' and the untrained agent's (None: no
    untrained reference): "not shown" where the untrained agent passes too, the trained
    verdict with a note where it partly passes, else the trained verdict."""
    if untrained in PASSES:
        return f"{NOT_SHOWN} (the untrained agent also passes; trained: {trained})"
    if untrained == PARTLY:
        return f"{trained} (the untrained agent: {PARTLY})"
    return trained


def claims(res: dict) -> list[dict]:
    """The paper's claims about its figures, each with the measurement, the untrained
    agent's measurement and verdict (``untrained``, ``untrained_verdict``: None where it
    has none), the trained runs' verdict (``trained_verdict``) and the claim's
    ``verdict`` (``verdict(trained, untrained)``)."""
    out = []
    for c in _claims_of(res):
        trained = c.grade(res["runs"][str(c.n)])
        u = None if c.no_untrained else res.get("untrained", {}).get(str(c.n))
        if u:
            uv, utext = c.grade([u]), c.brief([u])
        else:
            uv, utext = None, f"{NO_UNTRAINED}" + (f" ({c.no_untrained})" if c.no_untrained
                                                  else "")
        out.append({"figure": c.figure, "claim": c.claim, "measured": c.measure(
            res["runs"][str(c.n)]), "verdict": verdict(trained, uv), "rule": c.rule,
            "trained_verdict": trained, "untrained_verdict": uv, "untrained": utext})
    return out

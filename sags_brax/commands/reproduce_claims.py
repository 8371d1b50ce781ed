"""The paper's claims about its figures, each with its measurement and a verdict, from the
results of ``sags-brax reproduce`` (``sags_brax.commands.reproduce``).

``claims(res)`` reads the per-seed records in ``res["runs"]`` and the untrained reference
in ``res["untrained"]``; the thresholds below are written into the report next to each
verdict.
"""

from __future__ import annotations

import math

import numpy as np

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


def mean_std(values):
    """``(mean, sample std)`` of the finite values (std 0 for one, nan for none)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], np.float64)
    if not len(v):
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


# ------------------------------------------------------------------------ the claims
def _vals(res, n, fn):
    out = []
    for r in res["runs"].get(str(n), []):
        try:
            v = fn(r)
        except (KeyError, TypeError, IndexError):
            continue
        if v is not None and math.isfinite(v):
            out.append(float(v))
    return out


def _ms(vals, fmt="{:.2f}") -> str:
    if not vals:
        return "n/a"
    m, s = mean_std(vals)
    per = ", ".join(fmt.format(v) for v in vals)
    return f"{fmt.format(m)} ± {fmt.format(s)} (seeds: {per})"


def _untrained(res, n, fn, fmt="{:.2f}") -> str:
    u = res["untrained"].get(str(n))
    try:
        v = fn(u) if u else None
    except (KeyError, TypeError, IndexError):
        v = None
    return "n/a" if v is None or not math.isfinite(v) else fmt.format(v)


def _pair01(r):
    cs = [c for c in r["geometry"]["composition"]["cases"]
          if c["i"] == 0 and c["j"] == 1 and not c["ambiguous"]]
    if not cs:
        return float("nan"), float("nan")
    return (float(np.mean([c["monotone_fraction"] for c in cs])),
            float(np.mean([c["mean_error_deg"] for c in cs])))


def _grade(ok: bool, partly: bool) -> str:
    return "supported" if ok else ("partly supported" if partly else "NOT supported")


def claims(res: dict) -> list[dict]:
    """The paper's claims about its figures, each with the measurement and a verdict."""
    out = []
    has2, has8 = "2" in res["runs"], "8" in res["runs"]

    def add(fig, claim, measured, verdict, rule):
        out.append({"figure": fig, "claim": claim, "measured": measured, "verdict": verdict,
                    "rule": rule})

    for n in sorted(int(k) for k in res["runs"]):
        tr = _vals(res, n, lambda r: r["log_q_trend"]["change"])
        fin = _vals(res, n, lambda r: r["log_q_trend"]["final"])
        ok = bool(tr) and all(abs(v) < PLATEAU for v in tr)
        add(f"training, n = {n}", "trained until the average log q converged",
            f"log q over the last 10% of iterations {_ms(fin, '{:.3f}')}; change from the "
            f"10% before {_ms(tr, '{:+.4f}')}",
            "converged" if ok else "NOT converged (log q still moving)",
            f"converged if |change| < {PLATEAU} in every seed")
    if has2:
        ang = _vals(res, 2, lambda r: r["geometry"]["gradient_angle"]["mean_deg"])
        ang_in = _vals(res, 2, lambda r: r["geometry"].get(
            "gradient_angle_interior", {}).get("mean_deg", float("nan")))
        ang_dir = _vals(res, 2, lambda r: r["geometry"].get("mean_direction_angle_deg",
                                                           float("nan")))
        m = np.mean(ang) if ang else float("nan")
        add("Fig. 1", "n = 2: the gradients of the two skills are orthogonal",
            f"mean angle between the lines of grad L0 and grad L1 over a 21 x 21 grid "
            f"{_ms(ang, '{:.1f}')}°; untrained "
            f"{_untrained(res, 2, lambda u: u['geometry']['gradient_angle']['mean_deg'], ONE)}°"
            f"; in the interior (|x|, |y| <= 0.7) {_ms(ang_in, '{:.1f}')}°; between the "
            f"two skills' mean gradient directions {_ms(ang_dir, '{:.1f}')}°",
            _grade(m >= ORTHOGONAL_DEG[0], m >= ORTHOGONAL_DEG[1]),
            f"supported if the mean >= {ORTHOGONAL_DEG[0]:g}°, partly if >= "
            f"{ORTHOGONAL_DEG[1]:g}° (90° = orthogonal)")
    for n, fig in ((2, "Fig. 2"), (8, "Figs. 2, 8 (n = 8)")):
        if str(n) not in res["runs"]:
            continue
        al = _vals(res, n, lambda r: r["geometry"]["alignment"]["mean_deg"])
        m = np.mean(al) if al else float("nan")
        add(fig, f"n = {n}: skills line up with the gradients of the latent field",
            f"angle between the displacement of w = ±e_i (50 greedy steps) and ± the mean "
            f"gradient direction of L_i: {_ms(al, '{:.1f}')}°; untrained "
            f"{_untrained(res, n, lambda u: u['geometry']['alignment']['mean_deg'], '{:.1f}')}°"
            " (90° = chance)",
            _grade(m <= ALIGN_DEG[0], m <= ALIGN_DEG[1]),
            f"supported if <= {ALIGN_DEG[0]:g}°, partly if <= {ALIGN_DEG[1]:g}°")
    for n, fig, what in ((2, "Fig. 3", "all sign choices of the two skills"),
                         (8, "Fig. 5", "all pairs and sign choices")):
        if str(n) not in res["runs"]:
            continue
        mono = _vals(res, n, lambda r: r["geometry"]["composition"]["monotone_fraction"])
        err = _vals(res, n, lambda r: r["geometry"]["composition"]["mean_error_deg"])
        mm = np.mean(mono) if mono else float("nan")
        me = np.mean(err) if err else float("nan")
        um = _untrained(res, n, lambda u: u["geometry"]["composition"]["monotone_fraction"])
        ue = _untrained(res, n, lambda u: u["geometry"]["composition"]["mean_error_deg"],
                        "{:.1f}")
        sc = _vals(res, n, lambda r: r["geometry"]["composition"]["scored"] / max(
            1, r["geometry"]["composition"]["scored"] + r["geometry"]["composition"][
                "ambiguous"]))
        text = (f"interpolating attention (11 steps, greedy, 50 steps, {what}): fraction "
                f"of steps whose heading turns monotonically {_ms(mono)}, mean error "
                f"against the linear arc {_ms(err, '{:.1f}')}°; untrained {um}, {ue}° "
                f"(scored: interpolations whose endpoint headings are 20° to 170° apart, "
                f"{_ms(sc)} of them)")
        if n > 2:
            p = [v for v in (_pair01(r) for r in res["runs"][str(n)])
                 if math.isfinite(v[0])]
            if p:
                text += (f"; first two skills only (the paper's Fig. 5): monotone "
                         f"{_ms([a for a, _ in p])}, error {_ms([b for _, b in p], '{:.1f}')}°")
        add(fig, f"n = {n}: skills combine in a semantically meaningful way, direction "
            "being interpolated as attention is", text,
            _grade(mm >= COMPOSE[0][0] and me <= COMPOSE[0][1],
                   mm >= COMPOSE[1][0] and me <= COMPOSE[1][1]),
            f"supported if monotone >= {COMPOSE[0][0]:g} and error <= {COMPOSE[0][1]:g}°, "
            f"partly if >= {COMPOSE[1][0]:g} and <= {COMPOSE[1][1]:g}°")
    if has8:
        cov = _vals(res, 8, lambda r: r["eval"]["coverage"])
        m = np.mean(cov) if cov else float("nan")
        add("Fig. 4", "n = 8: 64 random skills visit almost every part of the state space",
            f"coverage of the 20 x 20 cells {_ms(cov)}; untrained "
            f"{_untrained(res, 8, lambda u: u['eval']['coverage'])}",
            _grade(m >= COVERAGE[0], m >= COVERAGE[1]),
            f"supported if >= {COVERAGE[0]:g}, partly if >= {COVERAGE[1]:g}")
        dups = _vals(res, 8, lambda r: len(r["geometry"]["direction_similarity"][
            "near_duplicates"]))
        mins = _vals(res, 8, lambda r: r["geometry"]["direction_similarity"][
            "min_line_angle_deg"])
        dist = _vals(res, 8, lambda r: r["geometry"]["direction_similarity"][
            "distinct_directions"])
        fc = _vals(res, 8, lambda r: r["geometry"]["field_correlation_max"])
        k = len(dups)
        some = k > 0 and sum(d >= 1 for d in dups) * 2 > k
        ud = _untrained(res, 8, lambda u: len(u["geometry"]["direction_similarity"][
            "near_duplicates"]), "{:.0f}")
        add("Fig. 8", "n = 8: some of the skills converged to being nearly identical",
            f"pairs of skills whose mean gradient lines are within {DUP_DEG:g}°: "
            f"{_ms(dups, '{:.0f}')}; smallest angle between two skills {_ms(mins, '{:.1f}')}° "
            f"(8 lines in the plane always have a pair within 180/8 = 22.5°); max |corr| "
            f"of two latent fields {_ms(fc)}; untrained: {ud} pairs",
            "supported" if some else "NOT supported",
            f"supported if a pair within {DUP_DEG:g}° exists in most seeds"
            + (". The untrained encoder has such pairs too, so they need not be learned"
               if ud not in ("n/a", "0") else ""))
        mostly = k > 0 and sum(d >= 4 for d in dist) * 2 > k
        add("Fig. 8", "n = 8: the gradients of the skills point in mostly different "
            "directions", f"distinct directions (lines > {DUP_DEG:g}° apart) among the 8 "
            f"skills: {_ms(dist, '{:.0f}')}; untrained "
            + _untrained(res, 8, lambda u: u["geometry"]["direction_similarity"][
                "distinct_directions"], "{:.0f}"),
            "supported" if mostly else "NOT supported",
            "supported if at least 4 of 8 distinct directions in most seeds")
        hit = _vals(res, 8, lambda r: r["eval"]["goal_hit"])
        end = _vals(res, 8, lambda r: r["eval"]["goal_end"])
        mh = np.mean(hit) if hit else float("nan")
        me = np.mean(end) if end else float("nan")
        add("Fig. 6", "n = 8: in-the-loop planning moves to the target and stops there",
            f"50 random goals, 400 steps, alpha 0.01: reached {_ms(hit)}, there at the end "
            f"{_ms(end)}; steps to arrive "
            f"{_ms(_vals(res, 8, lambda r: r['eval']['goal_steps']), '{:.0f}')} "
            "(a straight line needs about 31)",
            _grade(mh >= PLAN_HIT_END[0][0] and me >= PLAN_HIT_END[0][1],
                   mh >= PLAN_HIT_END[1][0] and me >= PLAN_HIT_END[1][1]),
            f"supported if hit >= {PLAN_HIT_END[0][0]:g} and end >= {PLAN_HIT_END[0][1]:g}, "
            f"partly if >= {PLAN_HIT_END[1][0]:g} and >= {PLAN_HIT_END[1][1]:g}")
        sw = {a: (_vals(res, 8, lambda r, a=a: r["sweep"][a]["goal_hit"]),
                  _vals(res, 8, lambda r, a=a: r["sweep"][a]["goal_end"]))
              for a in ("0", "0.01", "0.25")}
        means = {a: (np.mean(h) if h else float("nan"), np.mean(e) if e else float("nan"))
                 for a, (h, e) in sw.items()}
        best = means["0.01"][0] >= max(means["0"][0], means["0.25"][0]) - 0.02
        poor = means["0.25"][0] <= means["0.01"][0] - 0.05
        add("Fig. 6", "alpha = 0.01 plans best; the training alpha = 0.25 does poorly; "
            "greedy does better than 0.25 but can get stuck",
            "100 random goals (not the eval's), 400 steps: " + "; ".join(
                f"alpha {a}: hit {_ms(h)}, end {_ms(e)}" for a, (h, e) in sw.items()),
            _grade(best and poor, best or poor),
            "supported if 0.01 is within 0.02 of the best hit rate and 0.25 is at least 0.05 "
            "below it; partly if one holds")
        wp = _vals(res, 8, lambda r: r["eval"]["waypoint_done"])
        m = np.mean(wp) if wp else float("nan")
        add("Fig. 7", "n = 8: the agent follows a path of waypoints: skills are not bound "
            "to the start state", f"tours of 4 random waypoints completed in 800 steps: "
            f"{_ms(wp)}", _grade(m >= WAYPOINTS[0], m >= WAYPOINTS[1]),
            f"supported if >= {WAYPOINTS[0]:g}, partly if >= {WAYPOINTS[1]:g}")
    return out

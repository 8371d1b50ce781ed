"""Seeds and hyperparameter sweeps in one compiled program.

``sweep(config, out, seeds=8, grid={"lr": [1e-3, 3e-4]})`` trains every member, the
product of the grid and ``seeds`` consecutive seeds from ``config.seed``, as one
``jax.vmap`` over the whole training state (``programs.run_programs``). Only the fields of
``config.SWEEPABLE`` may vary: they enter the trainer as values, never as shapes or
branches, so one program serves every member. ``out`` then holds::

    sweep.json                 the members, their seeds and grid values
    summary.json, summary.md   each member's eval, and mean / spread per grid point
    <member>/                  a normal run directory (loadable, evaluable, resumable)

A member is named by its grid values and seed, e.g. ``lr0.001_seed3``. Where the config
stops when done (``config.stop_every``, ``sags_brax.stopping``), each member stops where
its single run would: it keeps the state of its first passing check while the program
goes on with the others, and the program ends when every member has stopped (or at
``config.iterations``). ``stop_every=0`` runs every member to the end.
"""

from __future__ import annotations

import itertools
import math
import os

from sags_brax import parallel
from sags_brax.config import SWEEPABLE, Config, ConfigError
from sags_brax.errors import InputError
from sags_brax.fileio import atomic_write, write_json
from sags_brax.rundir import RunDir, clear_dir
from sags_brax.runner import train_members
from sags_brax.stats import STD_NAME, mean_std

SUMMARY_KEYS = ("goal_hit", "goal_end", "goal_steps", "coverage", "log_q")


class SweepError(InputError):
    """A sweep was asked with a bad seed count or grid."""


def parse_grid(texts: list[str]) -> dict[str, list[float]]:
    """``["lr=1e-3,3e-4", "alpha=0.1"]`` -> ``{"lr": [0.001, 0.0003], "alpha": [0.1]}``."""
    grid: dict[str, list[float]] = {}
    for text in texts:
        if "=" not in text:
            raise SweepError(f"--grid expects key=v1,v2,..., got {text!r}")
        key, raw = (t.strip() for t in text.split("=", 1))
        try:
            values = [float(v) for v in raw.split(",")]
        except ValueError:
            raise SweepError(f"--grid {key}: expected comma-separated numbers, got "
                             f"{raw!r}") from None
        if key in grid:
            raise SweepError(f"--grid {key} is given twice; list its values once")
        grid[key] = values
    return grid


def members(config: Config, seeds: int = 1, grid: dict | None = None):
    """``[(name, config), ...]``: the grid's product times ``seeds`` seeds, each config
    validated (a value out of range fails here, before anything is written)."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise SweepError(f"--seeds {seeds!r} is out of range; allowed: an integer >= 1")
    grid = dict(grid or {})
    for key, values in grid.items():
        if key not in SWEEPABLE:
            why = ("it changes the program's shapes or branches, so it cannot vary inside "
                   "one program" if key in Config.help() else "no such config field")
            raise SweepError(f"--grid {key}: {why}; sweepable: {', '.join(SWEEPABLE)}")
        if not values or not all(isinstance(v, (int, float)) and math.isfinite(v)
                                 for v in values):
            raise SweepError(f"--grid {key}: expected finite numbers, got {values!r}")
    if config.seed + seeds - 1 > 2**31 - 1:
        raise SweepError(f"--seeds {seeds} from seed {config.seed} passes the largest seed")
    out = []
    keys = list(grid)
    for combo in itertools.product(*(grid[k] for k in keys)):
        for s in range(seeds):
            changes = dict(zip(keys, combo, strict=True), seed=config.seed + s)
            try:
                cfg = config.replace(**changes)
            except ConfigError as e:
                raise SweepError(f"--grid: {e}") from None
            name = "_".join([f"{k}{v:g}" for k, v in zip(keys, combo, strict=True)]
                            + [f"seed{cfg.seed}"])
            out.append((name, cfg))
    names = [n for n, _ in out]
    if len(set(names)) < len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise SweepError(f"--grid: two members would both be named {dup!r}; give each field "
                         "distinct values (as %g prints them)")
    return out


def sweep(config: Config, out: str | None = None, *, seeds: int = 1, grid: dict | None = None,
          force: bool = False, progress: bool = True, evaluate_at_end: bool = True,
          devices: int | None = None):
    """Train the sweep's members together (see the module doc); returns ``(names,
    agents)``. Without ``out`` nothing is written. ``devices`` > 1 splits the members
    over that many devices (their number must be a multiple of it)."""
    mem = members(config, seeds, grid)
    names = [n for n, _ in mem]
    outs = [os.path.join(out, n) if out else None for n in names]
    parallel.check_devices(devices, config, len(mem))  # before anything is written
    write = out is not None and parallel.is_main_process()
    runs = [None] * len(mem)
    if write:
        clear_dir(out, force, marker="sweep.json", kind="sweep", resumable=False)
        os.makedirs(out, exist_ok=True)
        write_json(os.path.join(out, "sweep.json"),
                   {"seeds": seeds, "grid": grid or {}, "members": names})
        runs = [RunDir.create(o, cfg) for (_, cfg), o in zip(mem, outs, strict=True)]
    agents = train_members([c for _, c in mem], runs, names=names, progress=progress,
                           evaluate_at_end=evaluate_at_end, devices=devices)
    if write:
        rows, groups = summarise(names, [c for _, c in mem], agents, grid or {})
        write_json(os.path.join(out, "summary.json"), {"members": rows, "groups": groups})
        atomic_write(os.path.join(out, "summary.md"),
                     summary_markdown(rows, groups, grid or {}).encode())
    return names, agents


def summarise(names, configs, agents, grid):
    """Per-member rows and per-grid-point mean / std (over seeds; ``stats.mean_std``) of
    ``SUMMARY_KEYS``."""
    rows = []
    for name, cfg, agent in zip(names, configs, agents, strict=True):
        ev = agent.eval or {}
        row = {"member": name, "seed": cfg.seed, **{k: getattr(cfg, k) for k in grid}}
        row.update({k: ev.get(k) for k in SUMMARY_KEYS})
        row["train_wall_time"] = ev.get("train_wall_time")
        row["error"] = agent.error
        rows.append(row)
    groups = []
    for combo in itertools.product(*(grid[k] for k in grid)) if grid else [()]:
        sel = [r for r in rows if all(r[k] == v for k, v in zip(grid, combo, strict=True))]
        g = {**dict(zip(grid, combo, strict=True)), "members": len(sel)}
        for k in SUMMARY_KEYS:
            vals = [r[k] for r in sel if r[k] is not None]
            if vals:
                g[k], g[k + "_std"] = mean_std(vals)
        groups.append(g)
    return rows, groups


def summary_markdown(rows, groups, grid) -> str:
    cols = list(grid) + list(SUMMARY_KEYS)
    lines = ["# Sweep summary", "", f"Mean +- {STD_NAME} over seeds:", "",
             "| " + " | ".join(list(grid) + ["members"] + list(SUMMARY_KEYS)) + " |",
             "|" + "---|" * (len(grid) + 1 + len(SUMMARY_KEYS))]
    for g in groups:
        cells = [f"{g[k]:g}" for k in grid] + [str(g["members"])]
        cells += [f"{g[k]:.3g} +- {g[k + '_std']:.2g}" if k in g else "-" for k in SUMMARY_KEYS]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Members:", "", "| member | seed | " + " | ".join(cols) + " |",
              "|" + "---|" * (len(cols) + 2)]
    for r in rows:
        cells = [r["member"], str(r["seed"])] + [f"{r[k]:g}" for k in grid]
        cells += ["-" if r[k] is None else f"{r[k]:.3g}" for k in SUMMARY_KEYS]
        if r["error"]:
            cells[-1] += f" (diverged: {r['error']})"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"

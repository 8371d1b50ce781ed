"""A process's start: how long ``import sags_brax.train`` takes, and which packages take it.

    python benchmarks/bench_startup.py [--repeats 7] [--against DIR]

Every ``sags-brax`` command that trains, evaluates or draws starts by importing the
trainer (JAX, Brax, MuJoCo's MJX and ours): a fixed cost of every run, cold or warm, and
of every test subprocess. Each repeat is a fresh interpreter under ``python -X
importtime``; the script prints the median (min-max) of the whole import and of the
cumulative time of the packages that dominate it (``PARTS``). With ``--against DIR``
the repeats alternate with ``DIR`` put first on ``PYTHONPATH`` (a ``pip install
--target DIR --no-deps`` of another version of a package) and it prints both and their
ratio per pair. That is how the ml_dtypes pin was measured: ``pip install --target
/tmp/mld_0.7.0 --no-deps ml_dtypes==0.7.0``, then ``--against /tmp/mld_0.7.0``
(docs/speed.md).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

# Packages whose cumulative import time is printed (a package nested in another counts
# in both).
PARTS = ("jax", "ml_dtypes", "mujoco", "mujoco.mjx", "brax", "flax", "optax", "sags_brax")


def import_times(pythonpath: str | None) -> dict[str, float]:
    """Seconds of ``import sags_brax.train`` in a fresh interpreter, whole (``total``) and
    per package of ``PARTS`` (cumulative, from ``-X importtime``), and the ml_dtypes
    version it loaded."""
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (pythonpath, env.get("PYTHONPATH")) if p)
    r = subprocess.run([sys.executable, "-X", "importtime", "-c",
                        "import sags_brax.train, ml_dtypes; print(ml_dtypes.__version__)"],
                       env=env, capture_output=True, text=True, check=True)
    out = {"version": r.stdout.strip()}
    for line in r.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cumulative, name = line.split("|")
        name = name.strip()
        if name in PARTS and name not in out:
            out[name] = int(cumulative) / 1e6
        if name == "sags_brax.train":
            out["total"] = int(cumulative) / 1e6
    return out


def summary(xs: list[float]) -> str:
    return f"{statistics.median(xs):.3f} s ({min(xs):.3f}-{max(xs):.3f})"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--against", default=None, metavar="DIR",
                   help="alternate with DIR first on PYTHONPATH and print the ratio")
    args = p.parse_args()
    if args.repeats < 1:
        raise SystemExit(f"--repeats must be >= 1, got {args.repeats}")
    if args.against and not os.path.isdir(args.against):
        raise SystemExit(f"--against {args.against!r} is not a directory")
    variants = {"as installed": None}
    if args.against:
        variants[f"with {args.against}"] = args.against
    runs: dict[str, list[dict]] = {k: [] for k in variants}
    import_times(None)  # a first start warms the file cache for both
    for _ in range(args.repeats):
        for name, path in variants.items():
            runs[name].append(import_times(path))
    for name, rs in runs.items():
        print(f"{name} (ml_dtypes {rs[0]['version']}): import sags_brax.train "
              f"{summary([r['total'] for r in rs])}")
        for part in PARTS:
            xs = [r[part] for r in rs if part in r]
            if xs:
                print(f"  {part:12s} {summary(xs)}")
    if args.against:
        a, b = runs.values()
        ratios = [y["total"] / x["total"] for x, y in zip(a, b, strict=True)]
        print(f"with {args.against} / as installed, per pair: "
              + ", ".join(f"{r:.2f}" for r in ratios)
              + f"; median {statistics.median(ratios):.2f}")


if __name__ == "__main__":
    main()

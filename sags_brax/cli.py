"""``sags-brax``: the parser and the dispatch to one module a subcommand
(``sags_brax.commands``: train, eval, plan, render, figures, reproduce, compare, report).

Every error a user can cause (an ``InputError``, see ``sags_brax.errors``) is printed as
one line, ``sags-brax: error: ...``, with exit code 2 and no traceback; anything else is a
bug and surfaces with its traceback.
"""

from __future__ import annotations

import argparse
import sys

from sags_brax.commands import compare, evaluate, figures, plan, render, report, reproduce, train
from sags_brax.errors import InputError
from sags_brax.hooks import DivergenceError
from sags_brax.programs import enable_cache

# one module a subcommand (``sags_brax.commands``), each with add_parser(sub) and run(args)
COMMANDS = {"train": train, "eval": evaluate, "plan": plan, "render": render,
            "figures": figures, "reproduce": reproduce, "compare": compare, "report": report}

VALUE_FLAGS = ("--goal", "--waypoints", "--skill", "--start")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sags-brax", description="SAGS skill discovery on "
                                "Brax/MJX: train, evaluate, plan, render.")
    p.add_argument("--no-compile-cache", action="store_true", help="do not use JAX's "
                   "persistent compilation cache (default: on, in ~/.cache/sags_brax/jax "
                   "or $SAGS_BRAX_CACHE; SAGS_BRAX_COMPILE_CACHE=0 also turns it off)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    for command in COMMANDS.values():
        command.add_parser(sub)
    return p


def _join_value_flags(argv: list[str]) -> list[str]:
    """``--goal -0.5,0.3`` -> ``--goal=-0.5,0.3``: argparse would read the value as a flag."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in VALUE_FLAGS and i + 1 < len(argv):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    argv = _join_value_flags(list(sys.argv[1:] if argv is None else argv))
    no_cache = "--no-compile-cache" in argv  # accepted before or after the command
    argv = [a for a in argv if a != "--no-compile-cache"]
    args = build_parser().parse_args(argv)
    if not no_cache:
        enable_cache()

    try:
        return COMMANDS[args.command].run(args)
    except InputError as e:  # bad user input only: any other ValueError is a bug
        print(f"sags-brax: error: {e}", file=sys.stderr)
        return 2
    except DivergenceError as e:
        print(f"sags-brax: error: {e} (last good checkpoint kept)", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"sags-brax: error: {e.strerror or e}: {e.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sags-brax: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""How a results file was made (``provenance``): the command line (a path in it relative to
the folder it ran in, or dropped with its flag where it lies outside: ``relative_paths``),
the source tree's commit, the date, the core count, the JAX devices and the eval seeds.
Shared by ``sags-brax train`` (a run's ``provenance.json``), ``compare`` and
``reproduce``."""

from __future__ import annotations

import datetime
import os
import platform
import re
import shlex
import subprocess
import sys

import jax

PROGRAM = "sags-brax"
_SHA = re.compile(r"[0-9a-f]{40}([0-9a-f]{24})?")  # SHA-1, or SHA-256


def source_commit(path: str | None = None) -> str:
    """The git commit of the source tree at ``path`` (default: this package's folder):
    ``git rev-parse HEAD``, plus ``-dirty`` where ``git status`` shows changes to tracked
    files; ``"unknown"`` where git or the repository is missing, or the folder's
    ``__init__.py`` is not tracked by it (a copy installed into an ignored virtualenv
    inside some repository is not that repository's source). Never raises."""
    here = path or os.path.dirname(os.path.abspath(__file__))

    def git(*args: str) -> str:
        r = subprocess.run(["git", *args], cwd=here, capture_output=True, text=True,
                           timeout=30, check=False)
        if r.returncode:
            raise OSError(r.stderr.strip())
        return r.stdout

    try:
        git("ls-files", "--error-unmatch", "__init__.py")
        sha = git("rev-parse", "HEAD").strip()
        dirty = git("status", "--porcelain", "--untracked-files=no").strip()
    except (OSError, subprocess.SubprocessError, UnicodeDecodeError):
        return "unknown"
    if not _SHA.fullmatch(sha):
        return "unknown"
    return sha + ("-dirty" if dirty else "")


def command_line(args, argv: list[str] | None = None) -> str:
    """The command line of the ``sags-brax`` command parsed into ``args``, as a shell
    takes it: ``argv`` (default ``sys.argv``) with the program named ``sags-brax`` where
    this process is that command (``sags-brax`` or ``python -m sags_brax.cli`` running
    ``args.command``); else (``cli.main`` called with a list, as the tests do) the
    equivalent command rebuilt from ``args``, every option spelled out."""
    argv = list(sys.argv if argv is None else argv)
    words = [a for a in argv[1:] if a != "--no-compile-cache"]
    if (argv and os.path.basename(argv[0]) in (PROGRAM, "cli.py")
            and words[:1] == [args.command]):
        return shlex.join([PROGRAM, *argv[1:]])
    words = [PROGRAM, args.command]
    for key, value in vars(args).items():
        if key in ("command", "no_compile_cache") or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            words.append(flag)
        elif isinstance(value, (list, tuple)):
            for v in value:
                words += [flag, str(v)]
        else:
            words += [flag, str(value)]
    return shlex.join(words)


def _devices() -> list[str]:
    try:
        return [str(d) for d in jax.devices()]
    except RuntimeError:  # no backend could start: the record still gets written
        return ["unknown"]


def relative_paths(words: list[str], root: str | None = None) -> list[str]:
    """The words of a command line with each absolute path made relative to ``root``
    (default the folder the command runs in: the project's, whose results it writes);
    a path outside ``root`` is dropped with the flag that takes it (``--out /tmp/x``,
    ``--out=/tmp/x``), so a results file names no temporary or home folder."""
    root = os.path.abspath(root or os.getcwd())
    out: list[str] = []
    for word in words:
        flag, eq, value = word.partition("=") if word.startswith("--") else ("", "", word)
        if not os.path.isabs(value):
            out.append(word)
        elif os.path.commonpath([root, os.path.abspath(value)]) == root:
            rel = os.path.relpath(value, root)
            out.append(f"{flag}={rel}" if eq else rel)
        elif not eq and out and out[-1].startswith("--"):
            out.pop()  # the flag that took the path goes with it
    return out


def provenance(command: str | None, eval_seeds: dict | None = None) -> dict:
    """How a results file was made: ``command`` (its command line; None for a call from
    Python), ``argv`` (this process's ``sys.argv``), ``commit`` (``source_commit``),
    ``date`` (now, UTC, ISO 8601), ``cores`` (``os.cpu_count()``), ``devices`` (JAX's),
    the platform, Python and JAX versions, and ``eval_seeds``: ``{label: [the final
    eval's seed of each run]}`` (the caller fills it in as runs are evaluated). Paths in
    ``command`` and ``argv`` are relative to the project or dropped (``relative_paths``)."""
    if command is not None:
        command = shlex.join(relative_paths(shlex.split(command)))
    argv = [os.path.basename(a) for a in sys.argv[:1]] + relative_paths(sys.argv[1:])
    return {"command": command, "argv": argv, "commit": source_commit(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec="seconds"),
            "cores": os.cpu_count(), "devices": _devices(), "platform": platform.platform(),
            "python": platform.python_version(), "jax": jax.__version__,
            "eval_seeds": {k: list(v) for k, v in (eval_seeds or {}).items()}}


def _seeds_text(eval_seeds: dict, names=None) -> str:
    """``eval seeds 1000, 1001 (n = 2, n = 8); 1000 (untrained)``: each label's distinct
    seeds in order, labels with the same seeds together."""
    groups: dict[tuple, list[str]] = {}
    for label, seeds in (eval_seeds or {}).items():
        distinct = tuple(dict.fromkeys("?" if s is None else str(s) for s in seeds))
        groups.setdefault(distinct, []).append((names or {}).get(label, label))
    if not groups:
        return "eval seeds not recorded"
    parts = [f"{', '.join(s) or 'none'} ({', '.join(who)})" for s, who in groups.items()]
    many = len(groups) > 1 or any(len(s) > 1 for s in groups)
    return f"eval seed{'s' if many else ''} " + "; ".join(parts)


def provenance_line(prov: dict | None, names=None) -> str:
    """One Markdown line of ``prov``: "Made by `<command>` at commit `<sha>` on <date>,
    <n> cores (<devices>); eval seeds ..." (``names``: display names of the eval seeds'
    labels)."""
    if not prov:
        return "Made by: not recorded (no command line, commit or date was kept)."
    cmd = f"`{prov['command']}`" if prov.get("command") else "a call from Python"
    devices = ", ".join(prov.get("devices") or []) or "unknown"
    return (f"Made by {cmd} at commit `{prov.get('commit', 'unknown')}` on "
            f"{prov.get('date', 'an unknown date')}, {prov.get('cores', '?')} cores (JAX "
            f"devices: {devices}); {_seeds_text(prov.get('eval_seeds'), names)}.")

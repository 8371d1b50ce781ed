"""One page per run (``sags-brax report``): what a run is and what it learned, in one HTML
file that works offline from a ``file://`` URL.

``report(runs, out)`` reads each run directory (``sags_brax.rundir``: config.json,
metrics.jsonl, eval.json, provenance.json) and writes ``out`` (default
``<run>/report.html``; for several runs ``report.html`` in the folder that holds them):

- the run: env, method, agent, skills, seed, env steps, training time, what stopped it,
  the config's fields beyond the env's defaults, how it was made (each command that
  trained it: command line, commit, date, cores, devices);
- the eval: the trained agent against uniformly random actions and the untrained agent,
  each metric with what it means on this env (``TaskSpec.metric_meanings``);
- training curves from metrics.jsonl, and the stopping rule's checks where logged;
- the paper's figures that fit the env (``report.media``; ``figures=False``: none);
- the run's videos, one filmed with ``render``'s defaults into ``<run>/render.mp4`` where
  it has none (``video=False``: no filming).

With several runs: one table with the runs side by side, their eval rows in one table,
their curves in one figure and a link to each run's own page where it has one; no figures
or videos (each run's page has them). Pictures are embedded PNG data; videos stay files
beside the page, linked by a relative path. The page has no JavaScript, its stylesheet is
inline and it fetches nothing. It is written atomically (``fileio.atomic_write``): an
error leaves no half-written page.
"""

from __future__ import annotations

import datetime
import os

from sags_brax.agent import load
from sags_brax.errors import InputError
from sags_brax.fileio import atomic_write
from sags_brax.report import media, page
from sags_brax.report.runs import RunInfo, build_env, read_run

__all__ = ["PAGE_NAME", "ReportError", "default_out", "report"]

PAGE_NAME = "report.html"


class ReportError(InputError):
    """A report cannot be written as asked: the message names the bad value."""


def report(runs, out: str | None = None, *, figures: bool = True, video: bool = True,
           seed: int = 0, note=None) -> str:
    """Write the page of ``runs`` (a run directory, or a list of them) to ``out`` (default
    ``default_out``); returns its path. ``figures``: draw (or reuse) the paper's figures;
    ``video``: film a video where the run has none; ``seed``: the figures' rollouts;
    ``note(text)``: told of slow steps (drawing, filming). Every input is checked before
    any work: a ``ReportError`` (or ``RunDirError``) names the bad one."""
    paths = [runs] if isinstance(runs, (str, os.PathLike)) else list(runs)
    paths = _check_runs(paths)
    infos = [read_run(p) for p in paths]  # a missing run or eval fails here, first
    out = check_out(default_out(paths) if out is None else os.fspath(out))
    note = note or (lambda text: None)
    html = _single(infos[0], out, figures, video, seed, note) if len(infos) == 1 else \
        _several(infos, out)
    try:
        atomic_write(out, html.encode("utf-8"))
    except OSError as e:
        raise ReportError(f"cannot write the report {out!r}: {e.strerror or e}") from None
    return out


def default_out(paths: list[str]) -> str:
    """``<run>/report.html``, or for several runs ``report.html`` in their common folder."""
    if len(paths) == 1:
        return os.path.join(paths[0], PAGE_NAME)
    common = os.path.commonpath([os.path.abspath(p) for p in paths])
    if os.path.dirname(common) == common:  # the file system's root
        raise ReportError(f"runs {', '.join(map(repr, paths))} share no folder to write "
                          "report.html in; give --out FILE")
    return os.path.join(common, PAGE_NAME)


def _check_runs(paths: list) -> list[str]:
    if not paths:
        raise ReportError("no run given: pass at least one run directory (--run DIR)")
    out = [os.fspath(p) for p in paths]
    seen = set()
    for p in out:
        if os.path.abspath(p) in seen:
            raise ReportError(f"run {p!r} is given twice")
        seen.add(os.path.abspath(p))
    return out


def check_out(out: str) -> str:
    """``out`` if a page can be written there: an ``.html`` name whose folder exists and
    is writable (or can be made); else a ``ReportError`` naming it."""
    if not out.lower().endswith((".html", ".htm")):
        raise ReportError(f"--out {out!r} must name an HTML file (.html)")
    if os.path.isdir(out):
        raise ReportError(f"--out {out!r} is a folder; give a file name such as "
                          f"{os.path.join(out, PAGE_NAME)!r}")
    folder = os.path.dirname(os.path.abspath(out))
    there = folder
    while not os.path.exists(there):  # the nearest folder that exists must take it
        there = os.path.dirname(there)
    if not os.path.isdir(there):
        raise ReportError(f"--out {out!r} cannot be written: {there!r} is not a folder")
    if not os.access(there, os.W_OK | os.X_OK):
        raise ReportError(f"--out {out!r} cannot be written: no permission to write in "
                          f"{there!r}")
    return out


def _footer() -> str:
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return f"written by <code>sags-brax report</code> on {now}"


def _single(info: RunInfo, out: str, figures: bool, video: bool, seed: int, note) -> str:
    agent = load(info.path) if figures or video else None
    env = agent.env if agent is not None else build_env(info.config)
    labels = [os.path.basename(os.path.normpath(info.path))]
    sections = [page.run_section(info, env), page.eval_section([info], [env], labels),
                media.curves_section([info], labels)]
    if figures:
        sections.append(media.figures_section(agent, info, note, seed))
    page_dir = os.path.dirname(os.path.abspath(out))
    sections.append(media.videos_section(agent, info, page_dir, video, note))
    return page.page(page.title(info), _footer(), sections)


def _several(infos: list[RunInfo], out: str) -> str:
    envs_ = _envs(infos)
    labels = labels_of([i.path for i in infos])
    page_dir = os.path.dirname(os.path.abspath(out))
    links = []
    for i in infos:
        own = os.path.join(i.path, PAGE_NAME)
        links.append(os.path.relpath(own, page_dir).replace(os.sep, "/")
                     if os.path.isfile(own) else None)
    sections = [page.side_by_side(infos, envs_, labels, links),
                page.eval_section(infos, envs_, labels), media.curves_section(infos, labels)]
    title = f"{len(infos)} runs: " + ", ".join(sorted({i.config.env for i in infos}))
    return page.page(title, _footer(), sections)


def _envs(infos: list[RunInfo]) -> list:
    """Each run's env, built once per distinct env config (features, backend)."""
    built: dict[tuple, object] = {}
    out = []
    for i in infos:
        c = i.config
        key = (c.env, c.encoder_features, c.backend, c.terminate, c.random_start)
        if key not in built:
            built[key] = build_env(c)
        out.append(built[key])
    return out


def labels_of(paths: list[str]) -> list[str]:
    """Short names of runs: their folder names, or where two share one, their paths
    below the folder that holds them all."""
    names = [os.path.basename(os.path.normpath(p)) for p in paths]
    if len(set(names)) == len(names):
        return names
    root = os.path.commonpath([os.path.abspath(p) for p in paths])
    return [os.path.relpath(os.path.abspath(p), root).replace(os.sep, "/") for p in paths]

"""The page's HTML: small helpers (escaping, tables, embedded images, the page shell with
its inline stylesheet) and the sections built from read runs (``sags_brax.report.runs``).

Every number of the eval table sits in a cell with ``data-run`` (the run's index),
``data-row`` (``trained``, ``random_policy``, ``untrained``), ``data-metric`` (the
eval.json key) and ``data-value`` (the JSON value itself), so that a test can read the
table back and compare it with eval.json."""

from __future__ import annotations

import base64
import html
import json
import math
from urllib.parse import quote

from sags_brax.report.runs import (
    LOG_Q_MEANING,
    METRICS,
    ROWS,
    RunInfo,
    agent_in_use,
    changed_fields,
    env_steps,
    eval_protocol,
    stopped_by,
    train_seconds,
    written_at,
)

STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 1.5em auto; max-width: 1150px;
       padding: 0 1em; color: #1d1d1f; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { margin-top: 1.6em; }
.sub { color: #555; margin-top: 0; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; margin: 0.6em 0; }
table.runs td { min-width: 14em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; vertical-align: top; }
th { background: #f2f2f2; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.chance td { color: #555; font-style: italic; }
code { font-size: 0.92em; background: #f4f4f4; padding: 0 0.2em; }
figure { margin: 1em 0; } figcaption { color: #444; font-size: 0.92em; }
.grid { display: grid; grid-template-columns: repeat(auto-fill, minmax(460px, 1fr));
        gap: 0 1.5em; align-items: start; }
.grid figure.wide { grid-column: 1 / -1; }
img { max-width: 100%; height: auto; }
video { max-width: 100%; background: #000; }
.note { color: #666; font-size: 0.92em; }
dt { font-weight: 600; } dd { margin: 0 0 0.4em 1.2em; }
"""


# ------------------------------------------------------------------------- helpers
def esc(text) -> str:
    return html.escape(str(text), quote=True)


def number(v) -> str:
    """A metric as the table shows it: integers whole, floats to 4 significant digits."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    if isinstance(v, int) or (float(v).is_integer() and abs(v) >= 1):
        return str(int(v))
    return f"{v:.4g}"


def table(head: list[str] | None, rows: list[list[str]], cls: str = "") -> str:
    """A table of already-escaped cells: ``head`` (None: no header row) and ``rows``;
    a cell that starts with ``<td`` or ``<th`` is taken whole."""
    def cell(c: str) -> str:
        return c if c.startswith(("<td", "<th")) else f"<td>{c}</td>"

    out = ['<div class="scroll">', f'<table class="{cls}">' if cls else "<table>"]
    if head is not None:
        out.append("<tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>")
    out += ["<tr>" + "".join(cell(c) for c in r) + "</tr>" for r in rows]
    return "\n".join(out + ["</table>", "</div>"])


def image(png: bytes, alt: str, caption: str, wide: bool = False) -> str:
    """A PNG embedded as a data URL, with its caption (``wide``: across the figure grid)."""
    data = base64.b64encode(png).decode("ascii")
    cls = ' class="wide"' if wide else ""
    return (f'<figure{cls}><img src="data:image/png;base64,{data}" alt="{esc(alt)}">'
            f"<figcaption>{esc(caption)}</figcaption></figure>")


def video(href: str, caption: str) -> str:
    """A video file beside the page (``href``: relative to the page), played in place."""
    src = quote(href)
    return (f'<figure><video controls muted loop playsinline preload="auto" '
            f'src="{src}"></video><figcaption>{esc(caption)} (<a href="{src}">'
            f"{esc(href)}</a>)</figcaption></figure>")


def page(title: str, subtitle: str, sections: list[str]) -> str:
    """The whole document: inline CSS, no script, nothing fetched."""
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(title)}</title>", f"<style>{STYLE}</style>", "</head>", "<body>",
        f"<h1>{esc(title)}</h1>", f'<p class="sub">{subtitle}</p>', *sections,
        "</body>", "</html>", ""])


def section(heading: str, *parts: str) -> str:
    return "\n".join([f"<h2>{esc(heading)}</h2>", *parts])


def grid(parts: list[str]) -> str:
    """Figures side by side, as many a row as fit."""
    return '<div class="grid">\n' + "\n".join(parts) + "\n</div>"


# ------------------------------------------------------------------- what it is
def title(info: RunInfo) -> str:
    c = info.config
    return f"{c.env}, {c.method}, {c.skills} skills, seed {c.seed}"


def _seconds(t: float | None) -> str:
    if t is None:
        return "not recorded"
    return f"{t:.1f} s" if t < 120 else f"{t / 60:.1f} min ({t:.0f} s)"


def _fields(fields: dict) -> str:
    if not fields:
        return "none: the env's defaults"
    return ", ".join(f"<code>{esc(k)}={esc(json.dumps(v))}</code>" for k, v in fields.items())


def made_by(info: RunInfo) -> str:
    """How the run was made: each command that trained it, or what is known without."""
    if not info.provenance:
        return ("not recorded (trained from Python, or before runs kept provenance.json); "
                f"config.json written {esc(written_at(info.run.config_path))}")
    lines = []
    for p in info.provenance:
        cmd = f"<code>{esc(p['command'])}</code>" if p.get("command") else "a call from Python"
        lines.append(f"{cmd} at commit <code>{esc(p.get('commit', 'unknown'))}</code> on "
                     f"{esc(p.get('date', 'an unknown date'))}, {esc(p.get('cores', '?'))} "
                     f"cores, JAX devices {esc(', '.join(p.get('devices') or ['unknown']))}")
    return "<br>".join(lines)


def facts(info: RunInfo, env) -> list[tuple[str, str]]:
    """``(label, HTML)`` of what the run is, for its table."""
    c = info.config
    return [("env", f"<code>{esc(c.env)}</code> (features <code>{esc(env.spec.feature)}</code>)"),
            ("method", esc(c.method)), ("agent", esc(agent_in_use(info, env))),
            ("skills", esc(c.skills)), ("seed", esc(c.seed)),
            ("env steps", f"{env_steps(info):,}"),
            ("training time", esc(_seconds(train_seconds(info)))),
            ("stopped by", esc(stopped_by(info))),
            ("config beyond the env's defaults", _fields(changed_fields(c))),
            ("final eval", f"seed {esc(info.eval.get('seed', '?'))}, goal rule "
                           f"{esc(info.eval.get('goal_rule') or 'none')}"),
            ("made by", made_by(info)), ("run directory", f"<code>{esc(info.path)}</code>")]


def run_section(info: RunInfo, env) -> str:
    return section("The run", table(None, [[f"<th>{k}</th>", v] for k, v in facts(info, env)]))


def side_by_side(infos: list[RunInfo], envs_, labels: list[str], links: list[str | None]) -> str:
    """The runs as columns, what each is as rows."""
    head = [""] + [f'<a href="{quote(h)}">{esc(k)}</a>' if h else esc(k)
                   for k, h in zip(labels, links, strict=True)]
    cols = [dict(facts(i, e)) for i, e in zip(infos, envs_, strict=True)]
    rows = [[f"<th>{k}</th>"] + [c[k] for c in cols] for k in cols[0]]
    return section("The runs side by side", table(head, rows, cls="runs"))


# ----------------------------------------------------------------------- the eval
def _shown(infos: list[RunInfo]) -> list[str]:
    """The metrics some row of some run has a value for."""
    return [m for m in METRICS if any(r.get(m) is not None for i in infos
                                      for r in i.rows().values())]


def eval_table(infos: list[RunInfo], labels: list[str]) -> str:
    """Each run's trained, random-actions and untrained rows; ``data-*`` on each cell."""
    metrics = _shown(infos)
    many = len(infos) > 1
    head = (["run"] if many else []) + ["policy"] + [esc(m) for m in metrics]
    rows = []
    for k, info in enumerate(infos):
        for key, row in info.rows().items():
            label = dict(ROWS)[key]
            cells = ([esc(labels[k])] if many else []) + [esc(label)]
            cells += [f'<td class="num" data-run="{k}" data-row="{key}" data-metric="{m}" '
                      f'data-value="{esc(json.dumps(row.get(m)))}">{number(row.get(m))}</td>'
                      for m in metrics]
            rows.append(f'<tr class="{"chance" if key != "trained" else ""}">'
                        + "".join(c if c.startswith("<td") else f"<td>{c}</td>" for c in cells)
                        + "</tr>")
    out = ['<div class="scroll">', "<table>",
           f"<tr>{''.join(f'<th>{h}</th>' for h in head)}</tr>", *rows, "</table>", "</div>"]
    return "\n".join(out)


def meanings(infos: list[RunInfo], envs_) -> str:
    """What each shown metric means, once per env (its spec and the eval's protocol)."""
    metrics = _shown(infos)
    out, seen = [], set()
    for info, env in zip(infos, envs_, strict=True):
        if info.config.env in seen:
            continue
        seen.add(info.config.env)
        words = env.spec.metric_meanings(eval_protocol(info, env.spec))
        words["log_q"] = LOG_Q_MEANING
        items = [f"<dt>{esc(m)}</dt><dd>{esc(words[m])}</dd>" for m in metrics if m in words]
        out.append(f"<p>What the numbers mean on <code>{esc(info.config.env)}</code>:</p>"
                   f"<dl>{''.join(items)}</dl>")
    return "\n".join(out)


def eval_section(infos: list[RunInfo], envs_, labels: list[str]) -> str:
    return section("The eval", '<p class="note">The trained agent against uniformly '
                   "random actions and against the agent as initialised (the chance "
                   "levels), measured the same way on the same goals.</p>",
                   eval_table(infos, labels), meanings(infos, envs_))

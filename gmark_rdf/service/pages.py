"""HTML pages of ``gmark serve``: the scene list, the scene viewer and the SPARQL editor.

The pages are small templates (``templates/*.html``) filled with escaped values and a JSON
config block; everything they run or style is served by the app from ``static/`` (no CDN:
the Content-Security-Policy allows only this origin). The viewer's script reads the JSON API
(``/kg/{id}/overview``, ``/answers/{task}``, ``/hypotheses/{h}``) and computes nothing of its
own. YASGUI (``static/vendor/``) is installed from the npm registry by the package build
(``hatch_build.py``); a checkout that was never built says so instead of serving a broken page.
"""

from __future__ import annotations

import html
import json
from collections.abc import Callable
from functools import cache
from pathlib import Path
from string import Template
from typing import Any, Final

from fastapi.responses import HTMLResponse

from gmark_rdf.rdf.store import PREFIXES
from gmark_rdf.resources import resource_dir

HERE: Final = Path(__file__).resolve().parent
STATIC_DIR: Final = HERE / "static"
VENDOR_FILES: Final = ("vendor/yasgui.min.js", "vendor/yasgui.min.css")
CSP: Final = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
              "img-src 'self' data:; font-src 'self' data:; connect-src 'self'; "
              "object-src 'none'; base-uri 'none'; frame-ancestors 'none'; form-action 'self'")
TASK_QUESTIONS: Final = (  # the picker's tasks; the server answers what its heads serve
    ("q1", "notable objects visible to me near my planned trajectory"),
    ("q2", "what objects might obstruct my view"),
    ("q3", "notable objects invisible to me near my planned trajectory"),
    ("q4", "anything I must be aware of given my planned trajectory"),
    ("q5", "where might those notable objects move, given my plan"),
    ("q6", "where might the other CAVs move, given their plans"),
    ("q7", "where might the notable objects move, given the CAVs' motion"),
    ("q8", "suggested speed and steering to avoid collision"),
    ("q9", "suggested future trajectory to avoid collision"),
)


def esc(value: object) -> str:
    return html.escape(str(value), quote=True)


def json_block(value: Any) -> str:
    """JSON safe inside ``<script type="application/json">`` (no ``</script>``, no ``<!--``)."""
    return (json.dumps(value, ensure_ascii=False).replace("<", "\\u003c")
            .replace(">", "\\u003e").replace("&", "\\u0026"))


@cache
def _template(name: str) -> Template:
    return Template((HERE / "templates" / name).read_text(encoding="utf-8"))


def render(name: str, *, title: str, heading: str, status: int = 200, head: str = "",
           body_class: str = "page", links: str = "", **values: str) -> HTMLResponse:
    """``templates/<name>`` with ``values`` inside the common ``page.html`` (all values already
    escaped), with the pages' security headers."""
    content = _template(name).substitute(values)
    text = _template("page.html").substitute(title=title, heading=heading, head=head,
                                              body_class=body_class, links=links,
                                              content=content)
    return HTMLResponse(text, status_code=status, headers={
        "Content-Security-Policy": CSP, "X-Content-Type-Options": "nosniff",
        "Cache-Control": "no-store"})


def _message(title: str, status: int, text: str, pager: str = "") -> HTMLResponse:
    return render("scenes.html", title=title, heading=f"gmark-rdf · {title.lower()}",
                  status=status, summary=text, table="", pager=pager)


def missing_vendor_files() -> list[str]:
    return [name for name in VENDOR_FILES if not (STATIC_DIR / name).is_file()]


def scene_list_page(listing: dict[str, Any], link: Callable[[str], str]) -> HTMLResponse:
    """The stored scenes (``overview.recent_scenes``), a page at a time, newest first;
    ``link(scene_id)`` is the viewer's path of a scene."""
    scenes, offset, limit, total = (listing[k] for k in ("scenes", "offset", "limit", "total"))
    if not scenes:
        summary = ("No scenes stored yet: POST one to /kg, e.g. <code>curl -X POST "
                   "http://HOST/kg -H 'Content-Type: application/json' --data @scene.json"
                   "</code>." if total == 0 else f"No scenes on this page ({total} in all).")
        table = ""
    else:
        summary = (f"Scenes {offset + 1}–{offset + len(scenes)} of {total}, newest first "
                   "(by the scene's timestamp).")
        rows = "".join(
            f'<tr><td><a href="{esc(link(s["scene_id"]))}">{esc(s["scene_id"])}'
            f'</a></td><td class="num">{s["timestamp_s"]:.2f}</td>'
            f'<td class="num">{s["agents"]}</td><td class="num">{s["hypotheses"]}</td></tr>'
            for s in scenes)
        table = ('<table class="scenes"><thead><tr><th scope="col">scene</th>'
                 '<th scope="col">timestamp (s)</th><th scope="col">CAVs</th>'
                 f'<th scope="col">hypotheses</th></tr></thead><tbody>{rows}</tbody></table>')
    links = []
    if offset > 0:
        links.append(f'<a rel="prev" href="/view?offset={max(0, offset - limit)}&amp;'
                     f'limit={limit}">← newer</a>')
    if offset + limit < total:
        links.append(f'<a rel="next" href="/view?offset={offset + limit}&amp;limit={limit}">'
                     "older →</a>")
    return render("scenes.html", title="Stored scenes", heading="gmark-rdf · stored scenes",
                  summary=summary, table=table, pager=" ".join(links))


def viewer_page(scene_id: str, api: str) -> HTMLResponse:
    """The bird's-eye viewer of one stored scene (its script fetches the data from ``api``,
    the scene's ``/kg/...`` path)."""
    options = "".join(f'<option value="{t}">{t.upper()} — {esc(q)}</option>'
                      for t, q in TASK_QUESTIONS)
    config = {"scene_id": scene_id, "api": api, "tasks": [t for t, _ in TASK_QUESTIONS]}
    head = (f'<script type="application/json" id="gmark-config">{json_block(config)}</script>\n'
            '<script src="/static/view.js" defer></script>\n')
    return render("view.html", title=esc(scene_id), heading=f"Scene <code>{esc(scene_id)}</code>",
                  head=head, body_class="viewer", links=f'<a href="{esc(api)}">Turtle</a> ',
                  task_options=options)


def not_found_page(what: str) -> HTMLResponse:
    return _message("Not found", 404, esc(what), '<a href="/view">all stored scenes</a>')


@cache
def query_examples() -> tuple[dict[str, str], ...]:
    """``queries/*.rq`` as the editor's examples: name, the opening comment line, the text."""
    out = []
    for path in sorted(resource_dir("queries").glob("*.rq")):
        text = path.read_text(encoding="utf-8")
        first = text.splitlines()[0].lstrip("# ").strip() if text else ""
        out.append({"name": path.stem, "title": first, "query": text})
    return tuple(out)


def sparql_page(query: str | None) -> HTMLResponse:
    """YASGUI over this server's ``/sparql``, with the project's prefixes and examples."""
    missing = missing_vendor_files()
    if missing:
        return _message("SPARQL", 503, esc(
            f"The SPARQL editor's files are not built ({', '.join(missing)} missing under "
            f"{STATIC_DIR}): reinstall the package (pip install -e . — the build runs npm ci "
            "and needs npm); the SPARQL Protocol itself works (ask with Accept: "
            "application/sparql-results+json)."))
    examples = query_examples()
    default = next((e for e in examples if e["name"] == "support"), examples[0])
    config = {"endpoint": "/sparql", "prefixes": PREFIXES, "examples": list(examples),
              "query": query, "default_example": default["name"]}
    head = ('<link rel="stylesheet" href="/static/vendor/yasgui.min.css">\n'
            f'<script type="application/json" id="gmark-config">{json_block(config)}</script>\n'
            '<script src="/static/vendor/yasgui.min.js" defer></script>\n'
            '<script src="/static/query.js" defer></script>\n')
    return render("sparql.html", title="SPARQL", heading="gmark-rdf · SPARQL", head=head,
                  body_class="page query")

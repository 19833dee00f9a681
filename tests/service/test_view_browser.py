"""The scene viewer and the SPARQL editor in a real browser: headless Chromium (Debian's
``chromium``) driven by Playwright, against a real ``gmark serve`` on 127.0.0.1 started here
and stopped by PID.

What the pages show is checked against the API and SPARQL, never against the page's own
data: the drawn ``data-hypothesis`` set against the scene's ``gmark:hasHypothesis`` IRIs, the
highlighted boxes against ``/answers/q3?asker=cav1`` and ``/answers/q5`` (with each object's
3 s future drawn, and Q9's waypoints), the occlusion marks against the
perspectives, the trace panel against ``/hypotheses/{h}``, the query page's rows against
``/sparql``. No request may leave 127.0.0.1 and no console error may occur (the pages' CSP
makes a CDN load one). Skipped, with the reason, when no Chromium is found — except under CI
(``CI`` set), where that is a failure: ``.ci/run`` installs it.

Screenshots go to ``$GMARK_SCREENSHOT_DIR`` (else the test's tmp dir); the README's
``docs/viewer.png`` is the real-frame one: ``GMARK_SCREENSHOT_DIR=docs python -m pytest -q
tests/service/test_view_browser.py -k real_frame`` (then renamed, see the README).
"""

from __future__ import annotations

import gzip
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from gmark_rdf.heads.answers import answer_tasks
from gmark_rdf.heads.retrieval import answer_from_kg
from gmark_rdf.pipeline import build_scene_graph
from gmark_rdf.rdf.sparql import load_query
from gmark_rdf.scene.random import random_scene
from gmark_rdf.sim.synth import synth_scene

from .conftest import free_port, stop_process, wait_http

pytestmark = [pytest.mark.browser, pytest.mark.integration]
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync"]
REAL_DEV = (Path(__file__).resolve().parents[2].parent / "shared" / "data" / "v2vgot_real_dev"
            / "test_dev.jsonl.gz")
GMARK = "https://w3id.org/gmark/ns#"
BROWSER_ACCEPT = "text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8"


def _unavailable(reason: str) -> None:
    if os.environ.get("CI"):
        pytest.fail(f"{reason}; CI must run the browser test (.ci/run installs chromium)")
    pytest.skip(reason)


def chromium_path() -> str:
    found = os.environ.get("GMARK_CHROMIUM") or shutil.which("chromium") \
        or shutil.which("chromium-browser")
    if found is None:
        _unavailable("no Chromium found (apt-get install -y chromium, or set GMARK_CHROMIUM)")
    return str(found)


class GmarkServer:
    """``gmark serve --memory`` on a free 127.0.0.1 port, stopped by PID. It answers with the
    rule heads (an empty models folder): the page draws whatever the API answers, and these
    tests pick scenes whose rule answers have objects to highlight."""

    def __init__(self) -> None:
        exe = Path(sys.executable).with_name("gmark")
        cmd = [str(exe)] if exe.is_file() else [sys.executable, "-m", "gmark_rdf.cli.main"]
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self._models = tempfile.TemporaryDirectory(prefix="gmark-no-models-")
        env = os.environ | {"GMARK_MODELS_DIR": self._models.name}
        self.proc = subprocess.Popen([*cmd, "serve", "--memory", "--port", str(self.port)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     env=env)
        wait_http(self.url + "/healthz", proc=self.proc)

    def post(self, scene: dict[str, Any]) -> str:
        r = httpx.post(self.url + "/kg", json=scene, trust_env=False, timeout=30)
        assert r.status_code == 201, r.text
        return str(r.json()["scene_id"])

    def get(self, path: str, **kw: Any) -> httpx.Response:
        return httpx.get(self.url + path, trust_env=False, timeout=30, **kw)

    def select(self, query: str) -> list[dict[str, str]]:
        r = httpx.post(self.url + "/sparql", content=query.encode(), trust_env=False,
                       headers={"Content-Type": "application/sparql-query",
                                "Accept": "application/sparql-results+json"}, timeout=30)
        assert r.status_code == 200, r.text
        return [{k: v["value"] for k, v in b.items()} for b in r.json()["results"]["bindings"]]

    def stop(self) -> None:
        stop_process(self.proc)
        self._models.cleanup()


@pytest.fixture(scope="module")
def server() -> Iterator[GmarkServer]:
    s = GmarkServer()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    executable = chromium_path()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("the playwright package is not installed (pip install -e '.[test]')")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=executable, args=CHROMIUM_FLAGS)
        yield b
        b.close()


class Watched:
    """A page with what it asked outside 127.0.0.1 and the console errors it logged."""

    def __init__(self, browser: Any, base: str) -> None:
        self.context = browser.new_context(viewport={"width": 1400, "height": 900})
        self.page = self.context.new_page()
        self.outside: list[str] = []
        self.errors: list[str] = []
        self.page.on("request", lambda r: None if r.url.startswith(base + "/") or
                     r.url.startswith("data:") else self.outside.append(r.url))
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error"
                     else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))

    def check_clean(self) -> None:
        assert self.outside == [], f"requests left the server: {self.outside}"
        assert self.errors == [], f"console errors: {self.errors}"


@pytest.fixture
def watched(browser: Any, server: GmarkServer) -> Iterator[Watched]:
    w = Watched(browser, server.url)
    yield w
    w.context.close()


def screenshot_dir(tmp_path: Path) -> Path:
    out = Path(os.environ.get("GMARK_SCREENSHOT_DIR") or tmp_path)
    out.mkdir(parents=True, exist_ok=True)
    return out


def q3_scene() -> dict[str, Any]:
    """A seeded random scene where Q3 for cav1 names at least two objects (so the highlight
    check compares real sets), found with the in-memory head."""
    for seed in range(50):
        raw = random_scene(seed, 2, 25)
        raw["scene_id"] = f"viewer-{seed}"
        if len(answer_from_kg(build_scene_graph(raw).kg, "q3", "cav1").objects) >= 2:
            return raw
    raise AssertionError("no seed in 0..49 gives Q3 for cav1 two objects")


def hypotheses_by_sparql(server: GmarkServer, scene_id: str) -> set[str]:
    graph = server.get("/kg/" + scene_id + "/overview").json()["graph"]
    rows = server.select(f"SELECT ?h WHERE {{ GRAPH <{graph}> {{ <{graph}> <{GMARK}"
                         "hasHypothesis> ?h } }")
    return {r["h"] for r in rows}


def drawn(page: Any, selector: str = "[data-hypothesis]", attr: str = "data-hypothesis"
          ) -> list[str]:
    return list(page.eval_on_selector_all(
        selector, f"els => els.map(e => e.getAttribute('{attr}'))"))


def check_highlights(page: Any, answer: dict[str, Any]) -> None:
    """The page highlights exactly the answer's objects: hypotheses on their boxes, other CAVs'
    bodies (objects of kind agent) on the agent's own drawing."""
    kinds = {o["kind"] for o in answer["objects"]}
    assert kinds <= {"hypothesis", "agent"}, kinds
    for kind, selector, attr in (("hypothesis", ".hyp.answer", "data-hypothesis"),
                                 ("agent", ".agent.answer", "data-agent")):
        want = {o["iri"] for o in answer["objects"] if o["kind"] == kind}
        assert set(drawn(page, selector, attr)) == want, kind


def open_view(w: Watched, server: GmarkServer, scene_id: str, query: str = "") -> None:
    w.page.goto(f"{server.url}/view/{scene_id}{'?' + query if query else ''}")
    w.page.wait_for_selector("body[data-state=ready]", timeout=20_000)


def test_viewer_draws_the_graph_answers_and_traces(server: GmarkServer, watched: Watched,
                                                    tmp_path: Path) -> None:
    sid = server.post(q3_scene())
    page = watched.page
    open_view(watched, server, sid)
    boxes = drawn(page)
    assert len(boxes) == len(set(boxes)) and set(boxes) == hypotheses_by_sparql(server, sid)

    page.select_option("#asker", "cav1")
    page.select_option("#task", "q3")
    page.wait_for_selector("body[data-answer=shown]")
    answer = server.get(f"/kg/{sid}/answers/q3", params={"asker": "cav1"}).json()
    want = {o["iri"] for o in answer["objects"] if o["kind"] == "hypothesis"}
    assert len(want) >= 2 and set(drawn(page, ".hyp.answer")) == want
    assert page.text_content("#answer .sentence") == answer["answer"]

    occluded = server.select(
        f"SELECT ?h WHERE {{ GRAPH ?g {{ ?g <{GMARK}hasHypothesis> ?h . ?h <{GMARK}"
        f"hasPerspective> ?v . ?v <{GMARK}forAgent> ?a ; <{GMARK}visibility> <{GMARK}Occluded> ."
        f" ?a <{GMARK}agentId> \"cav1\" . ?g <{GMARK}sceneId> \"{sid}\" }} }}")
    assert set(drawn(page, ".hyp.occluded")) == {r["h"] for r in occluded}

    check_highlights(page, answer)
    target = next(o["iri"] for o in answer["objects"] if o["kind"] == "hypothesis")
    page.locator(f'[data-hypothesis="{target}"]').click(force=True)
    page.wait_for_selector("body[data-trace=shown]")
    trace = server.get(f"/kg/{sid}/hypotheses/{target.rsplit('/', 1)[1]}").json()
    shown_obs = page.eval_on_selector_all(".trace-observations tbody tr",
                                          "rs => rs.map(r => r.cells[0].textContent)")
    assert shown_obs == [o["obs_id"] for o in trace["observations"]]
    shown_vis = page.eval_on_selector_all(
        ".trace-visibility tbody tr", "rs => rs.map(r => [r.cells[0].textContent, "
        "r.cells[1].textContent])")
    assert shown_vis == [[a, v["visibility"]] for a, v in trace["visibility"].items()]
    assert "task=q3" in page.url and "asker=cav1" in page.url

    page.check("#show-spatial")  # one line per hypothesis with a spatial relation to cav1
    related = server.select(
        f"SELECT DISTINCT ?h WHERE {{ GRAPH ?g {{ ?g <{GMARK}sceneId> \"{sid}\" ; <{GMARK}"
        f"hasHypothesis> ?h . ?h ?rel ?a . ?a <{GMARK}agentId> \"cav1\" . VALUES ?rel {{ "
        + " ".join(f"<{GMARK}{r}>" for r in ("frontOf", "behind", "leftOf", "rightOf", "near",
                                              "coincidesWith")) + " } } }")
    lines = page.eval_on_selector_all("line.relation", "ls => ls.map(l => l.dataset.from)")
    assert sorted(lines) == sorted(r["h"] for r in related)
    out = screenshot_dir(tmp_path) / "viewer-synthetic.png"
    page.uncheck("#show-spatial")
    page.screenshot(path=str(out))
    print(f"\nviewer screenshot: {out}")
    watched.check_clean()


def test_viewer_is_keyboard_reachable_and_says_when_a_task_is_not_served(
        server: GmarkServer, watched: Watched) -> None:
    sid = server.post(q3_scene())
    page = watched.page
    open_view(watched, server, sid)
    for _ in range(40):  # Tab from the top of the page to the first box
        page.keyboard.press("Tab")
        if page.evaluate("document.activeElement.hasAttribute('data-hypothesis')"):
            break
    else:
        raise AssertionError("Tab never reached a hypothesis")
    focused = page.evaluate("document.activeElement.dataset.id")
    label = page.evaluate("document.activeElement.getAttribute('aria-label')")
    assert focused in label and "confidence" in label
    page.keyboard.press("Enter")
    page.wait_for_selector("body[data-trace=shown]")
    assert page.inner_text("#trace h2") == f"Provenance trace: {focused}"

    for task in ("q5", "q9"):  # served or not, the page says what the API says
        status = server.get(f"/kg/{sid}/answers/{task}").status_code
        page.select_option("#task", task)
        page.wait_for_selector("body[data-answer=shown], body[data-answer=error]")
        if 400 <= status < 500:
            text = page.inner_text("#answer .error")
            assert f"{task.upper()} is not answered by this server" in text and str(status) in text
        else:
            assert status == 200 and page.get_attribute("body", "data-answer") == "shown"
    assert httpx.delete(f"{server.url}/kg/{sid}", trust_env=False).status_code == 204
    page.select_option("#task", "q4")  # the scene is gone: a 4xx, said in words
    page.wait_for_selector("body[data-answer=error]")
    text = page.inner_text("#answer .error")
    assert "Q4 is not answered by this server" in text and "404" in text and sid in text
    assert [e for e in watched.errors if "404" not in e] == []  # the 4xx is the only error
    assert watched.outside == []


def q5_scene() -> dict[str, Any]:
    """A seeded simulated scene where Q5 for the ego names at least two hypotheses."""
    for seed in range(30):
        raw = synth_scene(agents=2, seed=seed, history=3)
        raw["scene_id"] = f"viewer-q5-{seed}"
        raw["history"] = [f | {"scene_id": raw["scene_id"]} for f in raw["history"]]
        q5 = answer_tasks(build_scene_graph(raw).kg, "ego", ("q5",))[0]
        if sum(o.kind == "hypothesis" for o in q5.objects) >= 2:
            return raw
    raise AssertionError("no seed in 0..29 gives Q5 for the ego two hypotheses")


def test_viewer_draws_q5_futures_and_the_q9_trajectory(server: GmarkServer, watched: Watched,
                                                        tmp_path: Path) -> None:
    sid = server.post(q5_scene())
    page = watched.page
    open_view(watched, server, sid, "asker=ego&task=q5")
    page.wait_for_selector("body[data-answer=shown]")
    answer = server.get(f"/kg/{sid}/answers/q5", params={"asker": "ego"}).json()
    want = {o["iri"] for o in answer["objects"] if o["kind"] == "hypothesis"}
    assert len(want) >= 2 and set(drawn(page, ".hyp.answer")) == want
    lines = page.eval_on_selector_all(
        "g.future", "gs => gs.map(g => [g.dataset.object, Number(g.querySelector('circle')"
        ".getAttribute('cx')), Number(g.querySelector('circle').getAttribute('cy'))])")
    # one line per object, ending at its future (screen x = ego y, screen y = -ego x)
    assert sorted(lines) == sorted([o["iri"] or "", o["future"][1], -o["future"][0]]
                                   for o in answer["objects"])
    assert page.text_content("#answer .sentence") == answer["answer"]

    page.select_option("#task", "q9")
    page.wait_for_selector("body[data-answer=shown]")
    q9 = server.get(f"/kg/{sid}/answers/q9", params={"asker": "ego"}).json()
    assert page.locator("g.future").count() == 0  # the Q5 drawing is gone
    points = page.get_attribute('polyline.trajectory[data-key="waypoints"]', "points")
    ego = next(a for a in server.get(f"/kg/{sid}/overview").json()["agents"] if a["id"] == "ego")
    want_pts = [[ego["x_m"], ego["y_m"]], *q9["waypoints"]]
    assert [[float(v) for v in p.split(",")] for p in points.split()] == [
        [p[1], -p[0]] for p in want_pts]
    page.select_option("#task", "q5")
    page.wait_for_selector("g.future")
    out = screenshot_dir(tmp_path) / "viewer-q5.png"
    page.screenshot(path=str(out))
    print(f"\nQ5 screenshot: {out}")
    watched.check_clean()


def test_viewer_draws_200_objects(server: GmarkServer, watched: Watched) -> None:
    raw = random_scene(11, 3, 220)
    raw["scene_id"] = "viewer-200"
    sid = server.post(raw)
    open_view(watched, server, sid)
    n = len(drawn(watched.page))
    assert n >= 200 and n == len(hypotheses_by_sparql(server, sid))
    ms, ready = watched.page.evaluate("[window.gmarkView.drawMs, window.gmarkView.readyMs]")
    print(f"\n{n} hypotheses + 3 CAVs drawn in {ms:.1f} ms (SVG built and laid out; "
          f"{ready:.0f} ms from navigation to a drawn page, overview fetch included; "
          "headless Chromium)")
    watched.check_clean()


def test_query_page_runs_support_rq(server: GmarkServer, watched: Watched) -> None:
    server.post(q3_scene())
    page = watched.page
    page.goto(server.url + "/sparql", wait_until="load")
    page.wait_for_selector("body[data-state=ready]")
    page.select_option("#example", "support")
    assert page.evaluate("window.gmarkQuery.yasqe.getValue()") == load_query("support")
    page.click(".yasqe_queryButton")
    page.wait_for_selector("body[data-state=answered]")
    page.wait_for_selector(".yasr table tbody tr")
    rows = server.select(load_query("support"))
    summary = page.inner_text(".yasr_response_chip")
    assert summary.startswith(f"{len(rows)} result"), summary
    shown = page.eval_on_selector_all(".yasr table tbody tr", "rs => rs.map(r => "
                                      "Array.from(r.cells).map(c => c.textContent.trim()))")
    header = page.eval_on_selector_all(".yasr table thead th", "hs => hs.map(h => "
                                       "h.textContent.trim())")
    col = header.index("obsId")
    assert len(shown) == min(len(rows), 50)  # YASR's first page
    assert {r[col] for r in shown} <= {r["obsId"] for r in rows}
    watched.check_clean()


@pytest.mark.shared_data
def test_real_frame_with_an_answer(server: GmarkServer, watched: Watched,
                                   tmp_path: Path) -> None:
    """A real V2V4Real frame (test split, scene 3, frame 50, realistic detections, seed 0)
    with Q3 for CAV_1 highlighted: the README's screenshot."""
    if not REAL_DEV.is_file():
        pytest.skip(f"the real V2V-GoT-QA dev sample is absent at {REAL_DEV}")
    from gmark_rdf.perception.detection import PROFILES
    from gmark_rdf.sim.to_scene import frame_to_scene

    with gzip.open(REAL_DEV, "rt") as f:
        records = sorted((r for r in map(json.loads, f) if r["scene_index"] == 3),
                         key=lambda r: r["frame"])
    raw = frame_to_scene(records, 50, profile=PROFILES["realistic"], seed=0)
    sid = server.post(raw)
    page = watched.page
    open_view(watched, server, sid, "asker=cav1&task=q3")
    page.wait_for_selector("body[data-answer=shown]")
    answer = server.get(f"/kg/{sid}/answers/q3", params={"asker": "cav1"}).json()
    assert any(o["kind"] == "hypothesis" for o in answer["objects"])
    check_highlights(page, answer)
    assert set(drawn(page)) == hypotheses_by_sparql(server, sid)
    target = next(o["iri"] for o in answer["objects"] if o["kind"] == "hypothesis")
    page.locator(f'[data-hypothesis="{target}"]').click(force=True)
    page.wait_for_selector("body[data-trace=shown]")
    out = screenshot_dir(tmp_path) / "viewer-real-frame.png"
    page.screenshot(path=str(out))
    print(f"\nreal-frame screenshot: {out}")
    watched.check_clean()

"""Bounded load test of ``gmark serve`` on loopback: ingest, answers and SPARQL, concurrently.

Starts its own ``gmark serve --data <tmp>`` on 127.0.0.1 (free port), runs three phases with
``--clients`` concurrent threads each, then checks that every acknowledged scene is retrievable
with the triple count it was acknowledged with, and prints a JSON report.

    python bench/load.py --scenes 1000 --clients 8 --objects 8
    python bench/load.py --validate-engine pyshacl   # the reference engine, for comparison

Phases: (1) POST /kg?validate=false, (2) POST /kg (core SHACL validation), (3) a mix of
GET /kg/{id}/answers/{q1..q4} and SPARQL SELECTs on /sparql. Loopback only, bounded by
``--scenes`` / ``--requests``; nothing is sent anywhere else.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import random
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import quote, urlencode

import httpx
import pyoxigraph as ox

EXAMPLE = Path(__file__).resolve().parents[1] / "tests" / "data" / "scene_doc_example.json"


def make_scene(scene_id: str, objects: int, seed: int) -> dict[str, Any]:
    """Two CAVs (ego + a partner behind it with a plan) seeing ``objects`` cars ahead."""
    rng = random.Random(seed)
    raw = json.loads(EXAMPLE.read_text(encoding="utf-8"))
    raw["scene_id"] = scene_id
    ego, partner = raw["agents"]
    partner.update(pose={"x_m": -15.0, "y_m": 3.5, "yaw_rad": 0.0}, sensor_range_m=100.0,
                   planned_trajectory=[[-10.0, 3.5], [-5.0, 3.5], [0.0, 3.4], [5.0, 3.2]],
                   trajectory_dt_s=0.5)
    ego["observations"], partner["observations"] = [], []
    for k in range(objects):
        x, y = 8.0 + 9.0 * k, rng.uniform(-6.0, 6.0)
        if k % 3 != 2:
            ego["observations"].append({"obs_id": f"ego/{k}", "class": "car", "x_m": x, "y_m": y,
                                        "confidence": round(rng.uniform(0.5, 0.95), 3)})
        if k % 3 != 0:
            partner["observations"].append({
                "obs_id": f"cav1/{k}", "class": "car", "x_m": x + rng.uniform(-0.3, 0.3),
                "y_m": y + rng.uniform(-0.3, 0.3), "confidence": round(rng.uniform(0.5, 0.95), 3)})
    return raw


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def process_cpu_s(pid: int) -> tuple[float, float]:
    """User + system CPU seconds of process ``pid`` and of its live child processes (the
    ingest workers), from Linux /proc; NaN elsewhere."""
    own, children, found = 0.0, 0.0, False
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        if stat.parent.name == str(pid):
            own, found = cpu, True
        elif fields[1] == str(pid):
            children += cpu
    return (own, children) if found else (float("nan"), float("nan"))


def server_flushes(base: str) -> float:
    """The server's group-commit flush count (``gmark_store_flushes_total`` in /metrics)."""
    text = httpx.get(base + "/metrics", trust_env=False, timeout=30).text
    line = next((x for x in text.splitlines() if x.startswith("gmark_store_flushes_total ")), "")
    return float(line.split()[1]) if line else float("nan")


def percentile(values: list[float], p: float) -> float:
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, round(p / 100 * (len(s) - 1)))]


class Phase:
    def __init__(self, name: str) -> None:
        self.name = name
        self.latencies_ms: dict[str, list[float]] = {}
        self.errors: list[str] = []
        self.lock = threading.Lock()
        self.elapsed_s = 0.0
        self.server_cpu_s = 0.0
        self.workers_cpu_s = 0.0
        self.client_cpu_s = 0.0

    def record(self, kind: str, ms: float, error: str | None) -> None:
        with self.lock:
            self.latencies_ms.setdefault(kind, []).append(ms)
            if error:
                self.errors.append(error)

    def report(self) -> dict[str, Any]:
        n = sum(len(v) for v in self.latencies_ms.values())
        return {"phase": self.name, "requests": n, "seconds": round(self.elapsed_s, 3),
                "throughput_rps": round(n / self.elapsed_s, 1) if self.elapsed_s else None,
                "server_cpu_ms_per_request": round(self.server_cpu_s / n * 1e3, 2) if n else None,
                "ingest_workers_cpu_ms_per_request":
                    round(self.workers_cpu_s / n * 1e3, 2) if n else None,
                "client_cpu_ms_per_request": round(self.client_cpu_s / n * 1e3, 2) if n else None,
                "errors": len(self.errors), "error_samples": self.errors[:5],
                "latency_ms": {k: {"n": len(v), "p50": round(percentile(v, 50), 2),
                                   "p99": round(percentile(v, 99), 2),
                                   "max": round(max(v), 2)} for k, v in
                               sorted(self.latencies_ms.items())}}


class Conn:
    """One keep-alive HTTP/1.1 connection (stdlib): the clients share the machine's CPUs with
    the server, so they stay lean (httpx costs ~1 ms of CPU per request, this ~0.2 ms)."""

    def __init__(self, port: int) -> None:
        self.http = http.client.HTTPConnection("127.0.0.1", port, timeout=30)

    def request(self, method: str, path: str, body: bytes | None = None,
                headers: dict[str, str] | None = None) -> tuple[int, bytes]:
        try:
            self.http.request(method, path, body=body, headers=headers or {})
            resp = self.http.getresponse()
            return resp.status, resp.read()
        except (OSError, http.client.HTTPException):
            self.http.close()  # reconnect on the next request
            raise

    def close(self) -> None:
        self.http.close()


Job = Callable[[Conn], tuple[str, str | None]]


def run_phase(phase: Phase, jobs: list[Job], port: int, clients: int, server_pid: int) -> None:
    it = iter(jobs)
    lock = threading.Lock()

    def worker() -> None:
        c = Conn(port)
        try:
            while True:
                with lock:
                    job = next(it, None)
                if job is None:
                    return
                t0 = time.perf_counter()
                try:
                    kind, err = job(c)
                except (OSError, http.client.HTTPException) as exc:
                    kind, err = "transport", repr(exc)
                phase.record(kind, (time.perf_counter() - t0) * 1e3, err)
        finally:
            c.close()

    cpu0, own0 = process_cpu_s(server_pid), time.process_time()
    t0 = time.perf_counter()
    threads = [threading.Thread(target=worker) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    phase.elapsed_s = time.perf_counter() - t0
    cpu1 = process_cpu_s(server_pid)
    phase.server_cpu_s, phase.workers_cpu_s = cpu1[0] - cpu0[0], cpu1[1] - cpu0[1]
    phase.client_cpu_s = time.process_time() - own0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=1000, help="scenes per ingest phase")
    ap.add_argument("--objects", type=int, default=8, help="objects per scene")
    ap.add_argument("--clients", type=int, default=8, help="concurrent client threads")
    ap.add_argument("--requests", type=int, default=2000, help="requests in the query phase")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--validate-engine", default=None,
                    choices=("auto", "pyshacl", "shacl", "pyshacl-turbo"),
                    help="SHACL engine of the server's ingest validation "
                         "(GMARK_VALIDATION_ENGINE; default: the server's, auto)")
    ap.add_argument("--durability", default=None, choices=("flush", "wal"),
                    help="the server's GMARK_DURABILITY (default: the server's, flush)")
    ap.add_argument("--store-engine", default=None, choices=("journal", "rocksdb"),
                    help="the server's GMARK_STORE_ENGINE (default: the server's, a journal)")
    ap.add_argument("--no-queries", action="store_true", help="skip the answers/SPARQL phase")
    args = ap.parse_args(argv)
    env = dict(os.environ)
    if args.validate_engine:
        env["GMARK_VALIDATION_ENGINE"] = args.validate_engine
    if args.durability:
        env["GMARK_DURABILITY"] = args.durability
    if args.store_engine:
        env["GMARK_STORE_ENGINE"] = args.store_engine
    load_before = os.getloadavg()
    engine_used: str | None = None

    port = free_port()
    base = f"http://127.0.0.1:{port}"
    acked: dict[str, int] = {}
    ack_lock = threading.Lock()
    with tempfile.TemporaryDirectory(prefix="gmark-load-") as tmp:
        proc = subprocess.Popen([sys.executable, "-m", "gmark_rdf.cli.main", "serve", "--data",
                                 str(Path(tmp) / "store"), "--port", str(port)], env=env)
        try:
            deadline = time.monotonic() + 60
            while True:
                try:
                    httpx.get(base + "/healthz", trust_env=False, timeout=1)
                    break
                except httpx.TransportError:
                    if time.monotonic() > deadline or proc.poll() is not None:
                        raise SystemExit("gmark serve did not start") from None
                    time.sleep(0.1)

            def ingest(sid: str, raw: dict[str, Any], validate: bool) -> Job:
                body = json.dumps(raw).encode()  # encoded up front: the clients share the CPUs
                url = "/kg" + ("" if validate else "?validate=false")

                def job(c: Conn) -> tuple[str, str | None]:
                    status, data = c.request("POST", url, body,
                                             {"Content-Type": "application/json"})
                    if status != 201:
                        return "ingest", f"{status} {data[:200]!r}"
                    nonlocal engine_used
                    out = json.loads(data)
                    with ack_lock:
                        acked[sid] = out["counts"]["triples"]
                        if out["validation"]:
                            engine_used = out["validation"].get("engine", "pyshacl")
                    return "ingest", None
                return job

            reports = []
            for validate in (False, True):
                name = "ingest_validated" if validate else "ingest_unvalidated"
                jobs = []
                for i in range(args.scenes):
                    sid = f"load/{'v' if validate else 'n'}/{i:06d}"
                    jobs.append(ingest(sid, make_scene(sid, args.objects, args.seed + i), validate))
                phase = Phase(name)
                flushes0 = server_flushes(base)
                run_phase(phase, jobs, port, args.clients, proc.pid)
                rep = phase.report()
                rep["store_flushes"] = server_flushes(base) - flushes0
                reports.append(rep)

            rng = random.Random(args.seed)
            ids = sorted(acked)
            sparql = [
                "SELECT ?g (COUNT(*) AS ?n) WHERE { GRAPH ?g { ?h a <https://w3id.org/gmark/ns#"
                "ObjectHypothesis> } } GROUP BY ?g LIMIT 20",
                "SELECT ?h ?c WHERE { GRAPH ?g { ?h <https://w3id.org/gmark/ns#confidence> ?c } "
                "FILTER(?c > 0.9) } LIMIT 50",
            ]

            def answer(sid: str, task: str) -> Job:
                path = f"/kg/{quote(sid, safe='/')}/answers/{task}"

                def job(c: Conn) -> tuple[str, str | None]:
                    status, data = c.request("GET", path)
                    ok = status == 200 and "answer" in json.loads(data)
                    return "answer", None if ok else f"{status} {data[:200]!r}"
                return job

            def query(q: str) -> Job:
                path = "/sparql?" + urlencode({"query": q})
                accept = {"Accept": "application/sparql-results+json"}

                def job(c: Conn) -> tuple[str, str | None]:
                    status, data = c.request("GET", path, headers=accept)
                    ok = status == 200 and "results" in json.loads(data)
                    return "sparql", None if ok else f"{status} {data[:200]!r}"
                return job

            jobs = [answer(rng.choice(ids), rng.choice(("q1", "q2", "q3", "q4")))
                    if k % 4 else query(sparql[k // 4 % 2]) for k in range(args.requests)]
            if not args.no_queries:
                phase = Phase("answers_and_sparql")
                run_phase(phase, jobs, port, args.clients, proc.pid)
                reports.append(phase.report())

            missing, wrong = [], []
            with httpx.Client(base_url=base, trust_env=False, timeout=30) as c:
                for sid, n in sorted(acked.items()):
                    r = c.get(f"/kg/{sid}", headers={"Accept": "application/n-triples"})
                    if r.status_code != 200:
                        missing.append(sid)
                    elif len(list(ox.parse(r.content, format=ox.RdfFormat.N_TRIPLES))) != n:
                        wrong.append(sid)
                listed = c.get("/kg", params={"limit": 1}).json()["total"]
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    print(json.dumps({
        "command": "python bench/load.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "clients": args.clients, "objects_per_scene": args.objects,
        "validation_engine": engine_used,
        "server_env": {k: v for k, v in sorted(env.items()) if k.startswith("GMARK_")},
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(), "phases": reports,
        "consistency": {"acknowledged": len(acked), "listed": listed, "missing": len(missing),
                        "wrong_triple_count": len(wrong), "samples": (missing + wrong)[:5]},
    }, indent=2))
    return 0 if not missing and not wrong and not any(p["errors"] for p in reports) else 1


if __name__ == "__main__":
    sys.exit(main())

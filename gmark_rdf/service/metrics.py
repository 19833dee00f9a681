"""Prometheus text metrics: requests and latency by route, scenes stored, ingests, cut-offs."""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from typing import Final

from starlette.types import ASGIApp, Message, Receive, Scope, Send

_HIST: Final = "gmark_http_request_duration_seconds"
BUCKETS_S: Final = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)


class Metrics:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.requests: dict[tuple[str, str, int], int] = defaultdict(int)
        self.latency: dict[tuple[str, str], list[float]] = {}  # bucket counts + [sum, count]

    def observe(self, method: str, route: str, status: int, seconds: float) -> None:
        with self._lock:
            self.requests[(method, route, status)] += 1
            h = self.latency.setdefault((method, route), [0.0] * (len(BUCKETS_S) + 2))
            for i, b in enumerate(BUCKETS_S):
                if seconds <= b:
                    h[i] += 1
            h[-2] += seconds
            h[-1] += 1

    def render(self, gauges: dict[str, tuple[str, float]],
               counters: dict[str, tuple[str, dict[str, int]]]) -> str:
        lines = ["# HELP gmark_http_requests_total HTTP requests by method, route and status.",
                 "# TYPE gmark_http_requests_total counter"]
        with self._lock:
            for (m, r, s), n in sorted(self.requests.items()):
                labels = f'method="{m}",route="{r}",status="{s}"'
                lines.append(f"gmark_http_requests_total{{{labels}}} {n}")
            lines += ["# HELP gmark_http_request_duration_seconds Request latency by route.",
                      "# TYPE gmark_http_request_duration_seconds histogram"]
            for (m, r), h in sorted(self.latency.items()):
                lab = f'method="{m}",route="{r}"'
                for b, c in zip(BUCKETS_S, h, strict=False):
                    lines.append(f'{_HIST}_bucket{{{lab},le="{b}"}} {int(c)}')
                lines.append(f'{_HIST}_bucket{{{lab},le="+Inf"}} {int(h[-1])}')
                lines.append(f"gmark_http_request_duration_seconds_sum{{{lab}}} {h[-2]:.6f}")
                lines.append(f"gmark_http_request_duration_seconds_count{{{lab}}} {int(h[-1])}")
        for name, (help_, value) in gauges.items():
            lines += [f"# HELP {name} {help_}", f"# TYPE {name} gauge", f"{name} {value:g}"]
        for name, (help_, values) in counters.items():
            lines += [f"# HELP {name} {help_}", f"# TYPE {name} counter"]
            lines += [f'{name}{{outcome="{k}"}} {v}' for k, v in sorted(values.items())]
        return "\n".join(lines) + "\n"


class MetricsMiddleware:
    """Pure ASGI middleware: times each HTTP request and labels it with its route template."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        status = [500]

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            self.metrics.observe(scope["method"], path, status[0], time.perf_counter() - t0)



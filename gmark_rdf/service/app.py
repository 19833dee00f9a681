"""The FastAPI app factory. Thin: routes call :class:`SceneService` / :class:`QueryRunner`."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles

from gmark_rdf.rdf.journal import open_store_folder
from gmark_rdf.rdf.shacl import resolve_engine
from gmark_rdf.rdf.store import OxigraphStore, SceneStore
from gmark_rdf.service import pages, problems, routes_kg, routes_ops, routes_sparql, routes_view
from gmark_rdf.service.metrics import Metrics, MetricsMiddleware
from gmark_rdf.service.operations import SceneService, warm_up
from gmark_rdf.service.settings import Settings
from gmark_rdf.service.userquery import QueryRunner
from gmark_rdf.service.workers import IngestWorkers


def open_store(settings: Settings) -> SceneStore:
    """The configured backend: remote URL, else in-memory, else the on-disk folder."""
    if settings.store_url:
        from gmark_rdf.rdf.remote import RemoteStore

        return RemoteStore(settings.store_url, timeout_s=settings.store_timeout_s,
                           query_timeout_s=settings.query_timeout_s)
    if settings.memory:
        return OxigraphStore()
    # "flush": writes are flushed by the service's group commit before they are acknowledged;
    # "wal": acknowledged once in the journal file / RocksDB's write-ahead log.
    return open_store_folder(settings.data_dir, settings.store_engine, flush_each_write=False)


def create_app(settings: Settings | None = None, store: SceneStore | None = None) -> FastAPI:
    """The service over ``store`` (opened from ``settings`` at startup when not given; the app
    closes it at shutdown either way)."""
    settings = settings or Settings()
    metrics = Metrics()
    given = store

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = given if given is not None else open_store(settings)
        flush = store.flush if isinstance(store, OxigraphStore) and store.persistent \
            and settings.durability == "flush" else None
        engine = resolve_engine(settings.validation_engine)
        workers = IngestWorkers(settings.ingest_workers, warm_up,  # ready before serving
                                (settings.validation_level, engine)) \
            if settings.ingest_workers else None
        service = SceneService(store, flush, workers, validation_engine=engine,
                               models_dir=settings.models_dir)
        app.state.service = service
        app.state.runner = QueryRunner(store, timeout_s=settings.query_timeout_s,
                                       max_rows=settings.max_result_rows,
                                       workers=settings.query_workers,
                                       queue_s=settings.query_queue_s,
                                       after_update=service.wait_durable)
        try:
            yield
        finally:
            app.state.runner.close()
            if workers is not None:
                workers.close()
            store.close()

    app = FastAPI(title="gmark-rdf", version="0.1.0", lifespan=lifespan,
                  description="Provenance-aware cooperative knowledge graphs for connected "
                              "vehicles: scene graphs, SHACL validation, SPARQL, answers, traces.")
    app.state.settings = settings
    app.state.metrics = metrics
    problems.install(app, settings.retry_after_s)
    for module in (routes_kg, routes_sparql, routes_ops, routes_view):
        app.include_router(module.router)
    app.mount("/static", StaticFiles(directory=pages.STATIC_DIR), name="static")
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    app.add_middleware(problems.BodyLimit, max_bytes=settings.max_body_bytes)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                           allow_methods=["GET", "POST", "DELETE"], allow_headers=["*"])
    return app

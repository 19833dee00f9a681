"""Service settings: one object, read from the environment (prefix ``GMARK_``) or an env file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Everything the service can be configured with; ``GMARK_<NAME>`` overrides each field.

    Exactly one store backend is used: ``store_url`` (remote SPARQL 1.1 Protocol + Graph Store
    Protocol server), else ``memory`` (in-process, lost on exit), else ``data_dir`` (embedded
    on-disk store, the default: ``store_engine`` "journal" = served from memory, every write
    journaled to the folder; "rocksdb" = pyoxigraph's RocksDB store, for data beyond RAM;
    "auto" = what the folder holds, a journal for a new one).
    """

    model_config = SettingsConfigDict(env_prefix="GMARK_", env_file=None, extra="ignore")

    data_dir: Path = Path("gmark-data")
    memory: bool = False
    store_url: str | None = None
    store_engine: Literal["auto", "journal", "rocksdb"] = "auto"
    # on-disk store: "flush" = acknowledge after a group-committed fsync of the journal (RocksDB:
    # a flush to SST files), survives power loss; "wal" = acknowledge once written to the
    # journal file (RocksDB: its write-ahead log), survives a killed process, not power loss
    durability: Literal["flush", "wal"] = "flush"
    store_timeout_s: float = Field(default=10.0, gt=0)  # remote store: connect/read timeout
    retry_after_s: int = Field(default=5, ge=1)  # Retry-After sent with 503

    max_body_bytes: int = Field(default=8 * 1024 * 1024, ge=1024)  # request body cap (413 above)
    query_timeout_s: float = Field(default=10.0, gt=0)  # per user SPARQL query
    max_result_rows: int = Field(default=10_000, ge=1)  # user SELECT rows / CONSTRUCT triples cap
    query_workers: int = Field(default=4, ge=1)  # concurrent user queries (503 when all are busy)
    query_queue_s: float = Field(default=1.0, ge=0, le=60)  # wait for a busy worker, then 503
    update_token: str | None = None  # enables SPARQL Update at /sparql with this bearer token

    validate_default: bool = True  # POST /kg validates unless ?validate=false
    validation_level: Literal["core", "full"] = "core"
    # POST /kg builds and validates scenes in this many worker processes, in parallel with this
    # one (which serves HTTP and owns the store); None = auto: one per CPU beyond the first,
    # at most 4 (0 on one CPU: inline)
    ingest_processes: int | None = Field(default=None, ge=0)
    # SHACL engine of POST /kg: "auto" = the fastest installed one (the Rust `shacl` package,
    # then `pyshacl-turbo`), else pyshacl (the reference). A named engine must be installed
    # (startup fails otherwise). GET /kg/{id}/validation always uses pyshacl, the reference.
    validation_engine: Literal["auto", "pyshacl", "shacl", "pyshacl-turbo"] = "auto"
    max_page: int = Field(default=1000, ge=1)  # GET /kg page size cap
    # folder of the learned heads' model files (gmark-<semantics>.json, `gmark train --out`);
    # None = the models shipped in the package. Answers use them unless asked heads=rules.
    # It must exist (start-up fails otherwise); a semantics without its file answers by rules.
    models_dir: Path | None = None
    cors_origins: list[str] = Field(default_factory=list)  # CORS off unless listed

    @field_validator("models_dir")
    @classmethod
    def _models_folder(cls, value: Path | None) -> Path | None:
        # a folder that is not there would answer with the rule heads unannounced (the default
        # is learned when the folder holds the models): refused at start-up instead
        if value is not None and not value.is_dir():
            raise ValueError(
                f"{'not a folder' if value.exists() else 'no folder'} at {value}: give the "
                "folder of the learned heads' model files (gmark-<semantics>.json, written by "
                "`gmark train --out DIR`), or unset it for the models shipped in the package")
        return value

    @model_validator(mode="after")
    def _one_backend(self) -> Settings:
        if self.store_url and not self.store_url.startswith(("http://", "https://")):
            raise ValueError("store_url must be an http(s) URL, e.g. http://127.0.0.1:7878")
        return self

    @property
    def ingest_workers(self) -> int:
        if self.ingest_processes is not None:
            return self.ingest_processes
        return min(4, max(0, (os.cpu_count() or 1) - 1))

    @property
    def backend(self) -> str:
        return "remote" if self.store_url else "memory" if self.memory else "disk"

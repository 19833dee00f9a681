"""The HTTP service (FastAPI, thin): ``create_app(settings=None)``."""

from gmark_rdf.service.app import create_app
from gmark_rdf.service.settings import Settings

__all__ = ["Settings", "create_app"]

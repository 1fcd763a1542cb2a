"""The REST API (CONTRACT §5): `create_app` builds the FastAPI application."""

from egosim.api.app import create_app

__all__ = ["create_app"]

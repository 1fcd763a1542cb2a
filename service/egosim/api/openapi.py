"""The committed OpenAPI document: ``python -m egosim.api.openapi > openapi.json`` (a test checks for drift)."""

from __future__ import annotations

import json
import sys

from egosim.settings import Settings


def openapi_document() -> str:
    from egosim.api.app import create_app

    # Settings that do not depend on the environment, so the document is the same everywhere.
    spec = create_app(Settings(database_url="sqlite://", broker_url=None)).openapi()
    return json.dumps(spec, indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":
    sys.stdout.write(openapi_document())

"""Fixtures for the dashboard tests: a real `egosim serve` subprocess (embedded default) and a real headless
Chromium driven over the Chrome DevTools Protocol (egosim.testing.browser). Without Chromium the tests skip
with the reason, unless EGOSIM_REQUIRE_SERVICES=1 (CI), where that is a failure."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from egosim.testing.browser import BrowserUnavailable, Page, Served, chromium, serve, tab, wait_for_job
from egosim.testing.services import unavailable

__all__ = ["Page", "Served"]


@pytest.fixture(scope="session")
def served(tmp_path_factory) -> Iterator[Served]:
    """`egosim serve` in its own process: SQLite under a temp EGOSIM_DATA_DIR, in-process worker, a free port."""
    data_dir = tmp_path_factory.mktemp("egosim-dashboard-data")
    try:
        with serve(data_dir) as server:
            yield server
    except RuntimeError as exc:
        pytest.fail(str(exc))


@pytest.fixture(scope="session")
def session_file(tmp_path_factory) -> Path:
    from egosim.calibration import BodyCalibration
    from egosim.session import save_session
    from egosim.testing.motions import supine_motion

    path = tmp_path_factory.mktemp("dashboard-sessions") / "supine-dashboard.npz"
    save_session(supine_motion(BodyCalibration.for_age(8.0), n_frames=45, fps=30.0, seed=11), path)
    return path


@pytest.fixture(scope="session")
def browser(tmp_path_factory) -> Iterator[str]:
    """A headless Chromium; yields the HTTP address of its DevTools endpoint."""
    profile = tmp_path_factory.mktemp("chromium-profile")
    try:
        with chromium(profile) as devtools:
            yield devtools
    except BrowserUnavailable as exc:
        unavailable(str(exc))


@pytest.fixture
def page(browser) -> Iterator[Page]:
    """A fresh tab (its own sessionStorage) at 1280×800, closed after the test."""
    with tab(browser) as fresh:
        yield fresh


# -- a real job to view ------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def mimo_job(served, tmp_path_factory) -> tuple[str, Path]:
    """A MIMo job (every modality) on the first 150 frames of the bundled sample, through the API; yields its id
    and a folder with its downloaded streams.mcap and report.json."""
    from egosim import registry
    from egosim.python_api import sample_path

    if "mimo" not in registry.available():
        unavailable("the mimo embodiment is not installed (scripts/dev setup installs it)")
    sample = sample_path()
    folder = tmp_path_factory.mktemp("mimo-job")
    with served.client() as api, open(sample, "rb") as fh:
        session = api.post("/api/v1/sessions", files={"file": (sample.name, fh)},
                           data={"name": "sample 0:150", "age_months": "4"}).json()
        job = api.post("/api/v1/jobs", json={"session_id": session["id"], "embodiment": "mimo",
                                             "frames": {"start": 0, "stop": 150}}).json()
        done = wait_for_job(api, job["id"], timeout=300)
        assert done["status"] == "succeeded", done
        for name in ("streams.mcap", "report.json"):
            (folder / name).write_bytes(api.get(f"/api/v1/jobs/{job['id']}/artifacts/{name}").content)
    return job["id"], folder

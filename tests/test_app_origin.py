"""The inspector refuses WebSockets from other sites' pages.

A real server on the real slice and a real WebSocket client (the ``websockets`` library viser
runs on), speaking viser's subprotocol, with and without a foreign ``Origin``.
"""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
import viser
import websockets.exceptions
from websockets.sync.client import connect

from app.model.data import InspectorData
from app.view.server import InspectorServer, OriginPolicy

from .conftest import POSE_RESULTS

SUBPROTOCOL = f"viser-v{viser.__version__}"


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path_factory.getbasetemp() / "gbcache"))


@pytest.fixture(scope="module")
def server(ycbv_dir: Path, grippers_dir: Path):
    data = InspectorData(
        ycbv_dir,
        results=[POSE_RESULTS / "gdrnppso_ycbv-test.csv"],
        grippers_dir=grippers_dir,
        n_candidates=12,
    )
    srv = InspectorServer(
        data,
        port=0,
        workers=1,
        interactive_workers=0,
        worker_kind="thread",
        allow_origins=["https://inspector.example.org"],
    )
    yield srv
    srv.stop()


def _open(server: InspectorServer, origin: str | None) -> bytes:
    """Open the inspector's WebSocket as a browser page of ``origin`` would; its first frame."""
    with connect(
        f"ws://127.0.0.1:{server.port}",
        origin=origin,  # type: ignore[arg-type]
        subprotocols=[SUBPROTOCOL],  # type: ignore[list-item]
        open_timeout=10,
    ) as ws:
        return ws.recv(timeout=10)  # type: ignore[return-value]


@pytest.mark.parametrize(
    "origin", ["http://evil.example", "http://evil.example:{port}", "null", "http://127.0.0.1:1"]
)
def test_a_foreign_page_is_refused_and_logged(server, origin: str, caplog) -> None:
    origin = origin.format(port=server.port)
    with (
        caplog.at_level(logging.WARNING, logger="app.view.server"),
        pytest.raises(websockets.exceptions.InvalidStatus) as err,
    ):
        _open(server, origin)
    assert err.value.response.status_code == 403
    assert f"refused a WebSocket from origin {origin}" in caplog.text


@pytest.mark.parametrize(
    "origin",
    [
        "http://127.0.0.1:{port}",
        "http://localhost:{port}",
        "https://inspector.example.org",  # --allow-origin
        None,  # not a browser page
    ],
)
def test_its_own_page_and_allowed_origins_connect(server, origin: str | None, caplog) -> None:
    origin = origin.format(port=server.port) if origin else None
    with caplog.at_level(logging.WARNING, logger="app.view.server"):
        first = _open(server, origin)
    assert isinstance(first, bytes) and len(first) > 0
    assert "refused" not in caplog.text


def test_origin_policy_of_a_wildcard_bind() -> None:
    policy = OriginPolicy("0.0.0.0", lambda: 8080)
    assert policy.allows("http://localhost:8080")
    assert policy.allows("http://192.168.1.7:8080", "192.168.1.7:8080")  # its own address
    assert not policy.allows("http://evil.example:8080", "evil.example:8080")  # rebinding
    assert not policy.allows("http://192.168.1.7:8080", "192.168.1.8:8080")
    with pytest.raises(ValueError, match="--allow-origin 'ftp://x'"):
        OriginPolicy("127.0.0.1", lambda: 8080, ["ftp://x"])

"""The inspector server: one viser server, shared data and trial pool, one session per client."""

from __future__ import annotations

import http
import ipaddress
import logging
import socket
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import viser
import websockets.asyncio.server

from app.model.data import InspectorData
from app.model.first_view import first_view_scout
from app.view.session import ClientSession, SessionOptions
from app.workers.trial_pool import TrialPool

__all__ = ["InspectorServer", "OriginPolicy"]

log = logging.getLogger(__name__)

_LOOPBACK = ("127.0.0.1", "localhost", "::1")
_WILDCARD = ("0.0.0.0", "::", "")
_SERVE_HOOK = threading.Lock()
"""Held while a viser server starts with the origin check hooked into its handshake."""


def _normalise_origin(origin: str) -> str:
    """``scheme://host[:port]`` in lower case, the scheme's default port dropped."""
    parts = urlsplit(origin.strip().lower())
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise ValueError(f"--allow-origin {origin!r}: expected scheme://host[:port]")
    default = {"http": 80, "https": 443}[parts.scheme]
    try:
        port = parts.port
    except ValueError as exc:
        raise ValueError(f"--allow-origin {origin!r}: {exc}") from exc
    host = f"[{parts.hostname}]" if ":" in parts.hostname else parts.hostname
    return f"{parts.scheme}://{host}" + ("" if port in (None, default) else f":{port}")


class OriginPolicy:
    """Which browser pages may open the inspector's WebSocket.

    A page's ``Origin`` header must name this server itself (its bind address on its port, and
    the loopback names for a loopback or wildcard bind) or be one of ``allowed`` (the public
    origin of a reverse proxy). A request without ``Origin`` is not from a browser page and is
    accepted: a page on another site cannot omit it, so it cannot drive the inspector.
    """

    def __init__(self, host: str, port: Callable[[], int], allowed: Sequence[str] = ()) -> None:
        self.host = host
        self._port = port
        self.allowed = frozenset(_normalise_origin(o) for o in allowed)
        names = {host} if host not in _WILDCARD else set()
        if host in _LOOPBACK or host in _WILDCARD:
            names |= set(_LOOPBACK)
        if host in _WILDCARD:
            names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
        self._names = frozenset(n.lower() for n in names)

    def allows(self, origin: str | None, host_header: str | None = None) -> bool:
        if origin is None:
            return True
        try:
            normal = _normalise_origin(origin)
        except ValueError:
            return False  # "null" (sandboxed pages, files) and garbage
        if normal in self.allowed:
            return True
        parts = urlsplit(normal)
        port = parts.port or {"http": 80, "https": 443}[parts.scheme]
        if port != self._port():
            return False
        name = (parts.hostname or "").lower()
        if name in self._names:
            return True
        # A wildcard bind serves every address of the machine: the page's own host is fine
        # when it is an IP literal (a DNS name could be rebound to this machine by a stranger).
        if self.host in _WILDCARD and host_header is not None:
            try:
                ipaddress.ip_address(name)
            except ValueError:
                return False
            own = urlsplit(f"//{host_header.lower()}").hostname
            return own == name
        return False

    def process_request(self, connection: Any, request: Any) -> Any:
        """A websockets ``process_request`` hook: 403 for a WebSocket from a foreign page."""
        if request.headers.get("Upgrade", "").lower() != "websocket":
            return None
        origin = request.headers.get("Origin")
        if self.allows(origin, request.headers.get("Host")):
            return None
        peer = getattr(connection, "remote_address", None)
        log.warning(
            "refused a WebSocket from origin %s (peer %s): not this inspector's own page; "
            "behind a proxy, allow its origin with --allow-origin",
            origin,
            peer,
        )
        return connection.respond(http.HTTPStatus.FORBIDDEN, "WebSocket origin not allowed\n")


def _viser_server_with_origin_check(host: str, port: int, policy: OriginPolicy):
    """A ``viser.ViserServer`` whose WebSocket handshake runs ``policy`` first.

    viser builds its websockets server inside its background thread with its own
    ``process_request`` (the static file server) and no way to add one, so ``serve`` is wrapped
    while the server starts (``ViserServer()`` returns once it listens) and restored after.
    """
    real_serve = websockets.asyncio.server.serve

    def serve(*args: Any, **kwargs: Any) -> Any:
        inner = kwargs.get("process_request")

        def process_request(connection: Any, request: Any) -> Any:
            refused = policy.process_request(connection, request)
            if refused is not None:
                return refused
            return inner(connection, request) if inner is not None else None

        kwargs["process_request"] = process_request
        return real_serve(*args, **kwargs)

    with _SERVE_HOOK:
        websockets.asyncio.server.serve = serve  # type: ignore[misc]
        try:
            return viser.ViserServer(host=host, port=port, verbose=False)
        finally:
            websockets.asyncio.server.serve = real_serve  # type: ignore[misc]


class InspectorServer:
    """Serve ``data`` on ``host:port`` (localhost by default; a busy port is incremented).

    Parameters
    ----------
    workers
        Trial workers shared by every client for batch work and live trials; ``interactive_workers``
        more take only Run trial clicks (:mod:`app.workers.trial_pool`), so a click never waits
        in line.
    worker_kind
        ``process`` (default: one worker process per worker, parallel on every core, started in
        the background once the server is up) or ``thread`` (one GIL; for debugging).
    allow_origins
        Origins (``scheme://host[:port]``) besides the server's own whose pages may open its
        WebSocket, e.g. a reverse proxy's public origin; every other browser page is refused
        (:class:`OriginPolicy`) and the refusal logged.
    """

    def __init__(
        self,
        data: InspectorData,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        workers: int = 2,
        worker_kind: str = "process",
        interactive_workers: int = 4,
        options: SessionOptions | None = None,
        allow_origins: Sequence[str] = (),
    ) -> None:
        t0 = time.perf_counter()
        self.origins = OriginPolicy(host, lambda: self.port, allow_origins)
        self.data = data
        self.options = options or SessionOptions()
        self.pool = TrialPool(
            workers,
            kind=worker_kind,  # type: ignore[arg-type]
            interactive_workers=interactive_workers,
        )
        self.scout = first_view_scout(data, self.pool)
        """Finds the first view every new page opens on (:mod:`app.model.first_view`)."""
        self.sessions: dict[int, ClientSession] = {}
        self._lock = threading.Lock()
        self.server = _viser_server_with_origin_check(host, port, self.origins)
        self.server.gui.configure_theme(titlebar_content=None, control_width="large")
        self.server.scene.set_up_direction("+z")
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self.ready_s = time.perf_counter() - t0
        log.info("inspector ready on %s in %.2f s", self.url, self.ready_s)

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        host = self.server.get_host()
        shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
        return f"http://{shown}:{self.port}"

    def prewarm(self, *, wait: bool = False) -> threading.Thread:
        """Compute what the first page needs (instances, pose errors, grasp candidates, gripper
        display) in the background, so the first client does not wait for it."""

        def body() -> None:
            t0 = time.perf_counter()
            try:
                from app.model.state import Selection, resolve
                from graspbench_core.grippers.display import GripperDisplay

                d = self.data
                if not d.images:
                    return
                est = next(iter(d.estimators), "")  # the session's default
                sel = Selection(image=d.images[0], gripper=d.gripper_names()[0])
                if est:
                    sel = sel.with_(estimator=est, condition=d.conditions(est)[0])
                if self.options.first_view:  # where new pages open
                    found = self.scout.known()
                    start = found.selection if found is not None else None
                    if start is None and d.store_path is None:
                        start = self.scout.fallback()
                    sel = start or sel
                r = resolve(d, sel)
                spec = d.gripper(sel.gripper)
                d.cached(("gripper_display", sel.gripper), lambda: GripperDisplay(spec))
                req = None
                if r.instance is not None:
                    from app.workers.jobs import TrialRequest

                    req = TrialRequest(
                        spec=spec,
                        mesh=d.gt_mesh(r.instance.obj_id),
                        T_w2o=np.eye(4),
                        T_w2g=np.eye(4),
                        width_m=0.0,
                        mesh_key=f"gt:{r.instance.obj_id}",
                    )
                    if self.pool.kind == "thread":  # fills the convex-decomposition cache
                        from graspbench_core.physics_world import clear_world_cache, get_world

                        get_world(req.mesh, req.spec)
                        clear_world_cache()  # worlds are per thread: free this one
                if self.pool.kind == "process":  # each worker builds the first page's world
                    self.pool.start_workers(warm=req).join()
                log.info("prewarmed in %.2f s", time.perf_counter() - t0)
            except Exception:
                log.exception("prewarm failed (the page computes on demand)")
            finally:
                if self.options.first_view:
                    self.scout.start()

        thread = threading.Thread(target=body, name="prewarm", daemon=True)
        thread.start()
        if wait:
            thread.join()
        return thread

    def _connect(self, client: Any) -> None:
        t0 = time.perf_counter()
        try:
            session = ClientSession(client, self.data, self.pool, options=self.options)
        except Exception:
            log.exception("could not set up client %s", client.client_id)
            client.add_notification(
                "Inspector error", "could not set up the page; see the server log", color="red"
            )
            return
        with self._lock:
            self.sessions[client.client_id] = session
        log.info("client %s ready in %.2f s", client.client_id, time.perf_counter() - t0)

    def _disconnect(self, client: Any) -> None:
        with self._lock:
            session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    def wait_for_sessions(self, n: int, timeout_s: float = 30.0) -> list[ClientSession]:
        """Block until ``n`` clients have a session (for tests and benchmarks)."""
        end = time.perf_counter() + timeout_s
        while time.perf_counter() < end:
            with self._lock:
                if len(self.sessions) >= n:
                    return list(self.sessions.values())
            time.sleep(0.05)
        raise TimeoutError(f"{len(self.sessions)} of {n} clients connected in {timeout_s} s")

    def stop(self) -> None:
        with self._lock:
            sessions = list(self.sessions.values())
            self.sessions.clear()
        for s in sessions:
            s.close()
        self.server.stop()
        self.pool.shutdown()

"""The inspector server: one viser server, shared data and trial pool, one session per client."""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np
import viser

from .data import InspectorData
from .first_view import first_view_scout
from .session import ClientSession, SessionOptions
from .trial_pool import TrialPool

__all__ = ["InspectorServer"]

log = logging.getLogger(__name__)


class InspectorServer:
    """Serve ``data`` on ``host:port`` (localhost by default; a busy port is incremented).

    Parameters
    ----------
    workers
        Trial workers shared by every client for batch work and live trials; ``interactive_workers``
        more take only Run trial clicks (:mod:`app.trial_pool`), so a click never waits in line.
    worker_kind
        ``process`` (default: one worker process per worker, parallel on every core, started in
        the background once the server is up) or ``thread`` (one GIL; for debugging).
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
    ) -> None:
        t0 = time.perf_counter()
        self.data = data
        self.options = options or SessionOptions()
        self.pool = TrialPool(
            workers,
            kind=worker_kind,  # type: ignore[arg-type]
            interactive_workers=interactive_workers,
        )
        self.scout = first_view_scout(data, self.pool)
        """Finds the first view every new page opens on (:mod:`app.first_view`)."""
        self.sessions: dict[int, ClientSession] = {}
        self._lock = threading.Lock()
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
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
                from .gripper_view import GripperDisplay
                from .state import Selection, resolve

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
                    from .jobs import TrialRequest, trial_api

                    req = TrialRequest(
                        spec=spec,
                        mesh=d.gt_mesh(r.instance.obj_id),
                        T_w2o=np.eye(4),
                        T_w2g=np.eye(4),
                        width_m=0.0,
                        mesh_key=f"gt:{r.instance.obj_id}",
                    )
                    if self.pool.kind == "thread":  # fills the convex-decomposition cache
                        trial_api().get_world(req.mesh, req.spec)
                        trial_api().clear_world_cache()  # worlds are per thread: free this one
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

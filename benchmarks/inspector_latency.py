"""Inspector latency: Run trial → first streamed frame / outcome label, with 1 and 5 clients;
`graspbench demo` start → ready with the dataset cached; and time to the first filled filter
(a new page shows grasps that hold at the GT pose and fail at the estimate), with an empty
results cache (the first-view scout evaluates in the background) and with a warm one; time to
full charts on the demo (the demo experiment's gt->gt results run in the background at the first
start, cold; read back at the next, warm).

Clients are real websocket connections speaking viser's protocol (``viser-v1.1.1``), so the
server builds a full session (scene, panels) for each; the "click" is the server-side call the
Run trial button triggers (``ClientSession.run_trial``). Targets: first frame under
200 ms; outcome label under the trial's own simulated duration (faster than real time); start to
ready under 5 s. The machine is shared by several jobs: figures are noisy.

    .venv/bin/python benchmarks/inspector_latency.py [process|thread]
"""

from __future__ import annotations

import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgspec
import numpy as np
import viser
from websockets.sync.client import connect

from app.cli import demo_inspector_data
from app.view.server import InspectorServer
from app.view.session import ClientSession, SessionOptions
from graspbench_core.demo.make import make_demo

N_RUNS = 6
"""Trials per client per configuration."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_to_ready() -> tuple[float, float]:
    """Seconds from launching `graspbench demo` to its "ready" line and to the page answering."""
    port = _free_port()
    exe = Path(sys.executable).with_name("graspbench")
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [str(exe), "demo", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    ready = float("nan")
    try:
        for line in proc.stdout:
            if "inspector ready" in line:
                ready = time.perf_counter() - t0
                break
        import urllib.request

        urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).read(100)
        answered = time.perf_counter() - t0
    finally:
        proc.terminate()
        proc.wait(10)
    return ready, answered


class FakeBrowser:
    """A websocket client of the viser protocol that reads (and drops) every message."""

    def __init__(self, port: int) -> None:
        self.ws = connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=[f"viser-v{viser.__version__}"],
            max_size=None,
        )
        self.n_messages = 0
        # viser counts a client as connected once it reports its camera
        camera = {
            "type": "ViewerCameraMessage",
            "wxyz": (1.0, 0.0, 0.0, 0.0),
            "position": (1.0, 1.0, 1.0),
            "fov": 1.0,
            "near": 0.01,
            "far": 100.0,
            "image_height": 720,
            "image_width": 1280,
            "look_at": (0.0, 0.0, 0.0),
            "up_direction": (0.0, 0.0, 1.0),
        }
        self.ws.send(msgspec.msgpack.encode(camera))
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for _ in self.ws:
                self.n_messages += 1
        except Exception:
            pass

    def close(self) -> None:
        self.ws.close()


def _instrument(s: ClientSession) -> dict[str, float]:
    marks: dict[str, float] = {}
    show = s.player._show
    finished = s.trial_panel.finished

    def show_wrapped(frame, i, n):
        marks.setdefault("first_frame", time.perf_counter())
        show(frame, i, n)

    def finished_wrapped(*a, **k):
        marks.setdefault("label", time.perf_counter())
        finished(*a, **k)

    s.player._show = show_wrapped
    s.trial_panel.finished = finished_wrapped
    return marks


def time_to_filled_filter(root: Path, cache: Path) -> tuple[float, float, str]:
    """Seconds from a server's start on the demo (results cache in ``cache``) to a connected
    page listing at least one "gt success -> est fail" grasp; and from the page's connection.
    Returns ``(from_start_s, from_connect_s, what the page shows)``."""
    import os

    os.environ["GRASPBENCH_CACHE"] = str(cache)
    t0 = time.perf_counter()
    data = demo_inspector_data(root)
    server = InspectorServer(data, port=_free_port(), workers=2, worker_kind="process")
    server.prewarm()
    browser = FakeBrowser(server.port)
    try:
        (s,) = server.wait_for_sessions(1, timeout_s=120)
        t_connect = time.perf_counter()
        end = t_connect + 300
        while time.perf_counter() < end:
            if (
                s.selection.grasp_filter == "gt success -> est fail"
                and len(s.select_panel.grasp_ids) > 0
            ):
                break
            time.sleep(0.05)
        t = time.perf_counter()
        shown = s.first_view.describe() if s.first_view is not None else "(nothing found)"
    finally:
        browser.close()
        server.stop()
        os.environ.pop("GRASPBENCH_CACHE", None)
    return t - t0, t - t_connect, shown


LATENCY_GRIPPERS = ("robotiq_3f", "robotiq_2f_85", "franka")
"""Grippers tried in order for a default-instance selection whose grasps simulate (the paper's
unfiltered candidates of the narrow grippers all collide on the demo's first object)."""


def simulating_grasps(server: InspectorServer, limit: int = 20) -> tuple[str, list[int]]:
    """A gripper and grasps of the first image's first instance whose trial gets past the
    approach (simulated time > 0)."""
    from app.model.state import Selection, resolve
    from graspbench_core.trial import run_trial

    d = server.data
    est = d.estimators[0]
    for gripper in LATENCY_GRIPPERS:
        sel = Selection(
            image=d.images[0], gripper=gripper, estimator=est, condition=d.conditions(est)[0]
        )
        out = []
        for g in range(d.n_candidates):
            r = resolve(d, sel.with_(grasp=g))
            res = run_trial(
                d.gripper(sel.gripper),
                d.gt_mesh(r.instance.obj_id),
                r.poses.T_w2o_gt,
                r.T_w2g_exec,
                r.width_m,
                settings=d.trial_settings(full_lift=True),  # what the page runs by default
            )
            if res.sim_time_s > 0:
                out.append(g)
            if len(out) >= limit:
                break
        if out:
            return gripper, out
    return LATENCY_GRIPPERS[0], [0]


def run_clients(
    server: InspectorServer, n_clients: int, gripper: str, grasps: list[int]
) -> dict[str, list[float]]:
    browsers = [FakeBrowser(server.port) for _ in range(n_clients)]
    sessions = server.wait_for_sessions(n_clients, timeout_s=120)
    out: dict[str, list[float]] = {"first_ms": [], "label_ms": [], "sim_ms": [], "ratio": []}
    missing = 0
    try:
        for k in range(N_RUNS):
            marks = []
            for j, s in enumerate(sessions):  # a different grasp per client and run
                s.select(gripper=gripper, grasp=grasps[(k * n_clients + j) % len(grasps)])
            t_click = {}
            for s in sessions:
                m = _instrument(s)
                marks.append(m)
                t_click[id(s)] = time.perf_counter()
                s.run_trial()
            for s in sessions:
                assert s.trial.job.done.wait(60)
            end = time.perf_counter() + 30
            while time.perf_counter() < end and not all(
                "label" in m and "first_frame" in m for m in marks
            ):
                time.sleep(0.005)
            for s, m in zip(sessions, marks, strict=True):
                if "label" not in m:
                    missing += 1
                    continue
                t0 = t_click[id(s)]
                sim = s.trial.job.outcome.sim_time_s
                out["first_ms"].append(1e3 * (m.get("first_frame", np.nan) - t0))
                out["label_ms"].append(1e3 * (m["label"] - t0))
                out["sim_ms"].append(1e3 * sim)
                if sim > 0:
                    out["ratio"].append((m["label"] - t0) / sim)
            time.sleep(0.5)
    finally:
        for b in browsers:
            b.close()
        time.sleep(0.5)
    if missing:
        print(f"    warning: {missing} trial(s) showed no outcome label within 30 s")
    return out


def time_to_full_charts(root: Path, cache: Path) -> tuple[float, int, int]:
    """Seconds from the demo server's start until its background results are complete (the
    charts full for every gt->gt selection), with the per-user cache at ``cache``; the
    instances with an S_est per gripper then, and the tasks stored."""
    import os

    from app.model.demo_results import DemoResults
    from graspbench_core.metrics import s_est_table

    old = os.environ.get("GRASPBENCH_CACHE")
    os.environ["GRASPBENCH_CACHE"] = str(cache)
    try:
        data = demo_inspector_data(root)
        t0 = time.perf_counter()
        bg = DemoResults(data.experiment, workers=2, on_rows=data.rows_changed)
        data.add_row_source(bg.rows)
        bg.start().join()
        elapsed = time.perf_counter() - t0
        rows = data.known_rows()
        table = s_est_table(rows) if rows is not None else None
        n = 0 if table is None else int(table["s_est"].notna().sum())
        return elapsed, n, bg.tasks_total
    finally:
        if old is None:
            os.environ.pop("GRASPBENCH_CACHE", None)
        else:
            os.environ["GRASPBENCH_CACHE"] = old


def main() -> None:
    """Inspector latency benchmark."""
    import logging

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    root = make_demo().root
    print(f"demo dataset: {root}")
    ready, answered = start_to_ready()
    print(
        f"graspbench demo start → ready: {ready:.2f} s (page answers at {answered:.2f} s); "
        f"target < 5 s → {ready / 5.0:.2f} of target"
    )
    data = demo_inspector_data(root)
    kind = sys.argv[1] if len(sys.argv) > 1 else "process"  # or "thread"
    print(
        f"trial workers: 2 + 4 interactive-only {kind}es"
        if kind == "process"
        else f"trial workers: 2 + 4 interactive-only {kind}s"
    )
    # trial latency on the first image's first instance: no first view, no background
    # evaluations competing with the clicks (what the first figures measured)
    server = InspectorServer(
        data,
        port=_free_port(),
        workers=2,
        worker_kind=kind,
        options=SessionOptions(first_view=False, auto_evaluate=False),
    )
    server.prewarm(wait=True)
    gripper, grasps = simulating_grasps(server)
    print(f"{gripper} grasps of the first instance that get past the approach: {grasps}")
    try:
        for n in (1, 5):
            r = run_clients(server, n, gripper, grasps)
            first = [x for x in r["first_ms"] if np.isfinite(x)]
            print(
                f"{n} client(s), {len(r['label_ms'])} trials: click → first frame median "
                f"{statistics.median(first):.0f} ms (max {max(first):.0f}), target < 200 ms → "
                f"{statistics.median(first) / 200:.2f} of target"
            )
            sims = [s for s in r["sim_ms"] if s > 0]
            ratio = statistics.median(r["ratio"]) if r["ratio"] else float("nan")
            print(
                f"    click → outcome label median {statistics.median(r['label_ms']):.0f} ms "
                f"(max {max(r['label_ms']):.0f}); simulated trial duration median "
                f"{statistics.median(sims) if sims else 0:.0f} ms; label time / simulated "
                f"duration median {ratio:.2f} (target < 1)"
            )
    finally:
        server.stop()
    import inspect
    import tempfile

    from graspbench_core.trial import run_trial

    with tempfile.TemporaryDirectory(prefix="graspbench-latency-") as tmp:
        for label in ("empty results cache", "warm results cache"):
            total, page, shown = time_to_filled_filter(root, Path(tmp))
            print(
                f"first filled filter ({label}): {total:.1f} s after the server started, "
                f"{page:.1f} s after the page connected: {shown}"
            )
    with tempfile.TemporaryDirectory(prefix="graspbench-charts-") as tmp:
        for label in ("cold: nothing computed", "warm: the first start's results kept"):
            elapsed, n, tasks = time_to_full_charts(root, Path(tmp))
            print(
                f"demo charts full ({label}): {elapsed:.1f} s ({tasks} tasks, {n} "
                "(instance, estimator, gripper) points with an S_est)"
            )
    if "on_frame" in inspect.signature(run_trial).parameters:
        print("streaming: frames reach the page while the trial runs (run_trial on_frame)")
    else:
        print(
            "streaming: run_trial has no per-frame callback, so the recording is streamed after "
            "the trial returns (first frame = trial wall time + queueing)."
        )


if __name__ == "__main__":
    main()

"""Real-browser tests of the inspector: `graspbench demo` in a subprocess, headless Debian
chromium driven by playwright (recipe: ../shared/docs/VISER_AND_BROWSER.md).

Outcomes shown in the page are compared with direct calls of the trial function on the same
inputs (the demo dataset, the same seeded grasp candidates).
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.browser, pytest.mark.xdist_group("browser")]

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]
GRIPPER = "robotiq_3f"
"""On the demo's first instance (a pitcher base) the paper's unfiltered candidates of the narrow
parallel grippers all collide; the Robotiq 3F has grasps that hold and grasps that collide."""


SERVER_LOG: list[str] = []
"""Every line the demo server printed (its log included)."""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def demo_server(tmp_path_factory):
    """`graspbench demo` on a free port; yields its URL."""
    cwd = tmp_path_factory.mktemp("demo")
    port = _free_port()
    exe = Path(sys.executable).with_name("graspbench")
    proc = subprocess.Popen(
        [str(exe), "demo", "--port", str(port), "--export-dir", str(cwd / "exports")],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    lines = SERVER_LOG
    lines.clear()
    ready = threading.Event()

    def pump() -> None:
        for line in proc.stdout:
            lines.append(line)
            if "inspector ready" in line:
                ready.set()

    threading.Thread(target=pump, daemon=True).start()
    if not ready.wait(180):
        proc.kill()
        pytest.fail("graspbench demo did not become ready:\n" + "".join(lines[-40:]))
    url = re.search(r"(http://\S+)", [x for x in lines if "inspector ready" in x][-1])[1]
    yield url
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


@pytest.fixture(scope="module")
def demo_data():
    from app.cli import demo_inspector_data
    from graspbench_core.demo.make import make_demo

    return demo_inspector_data(make_demo().root)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if not CHROMIUM.is_file():
        # `make test` installs it; in CI a missing browser is a failure, not a skip.
        if os.environ.get("CI"):
            pytest.fail("Debian chromium is not installed (make browser-deps)")
        pytest.skip("Debian chromium is not installed (make browser-deps)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("profile")),
            executable_path=str(CHROMIUM),
            headless=True,
            args=ARGS,
            viewport={"width": 1280, "height": 720},
        )
        yield ctx
        ctx.close()


def _default_selection(data, **changes):
    from app.model.state import Selection

    est = data.estimators[0]
    sel = Selection(
        image=data.images[0],
        gripper=data.gripper_names()[0],
        estimator=est,
        condition=data.conditions(est)[0],
    )
    return sel.with_(**changes)


def _direct(data, sel):
    """The trial function called directly on what the page runs for ``sel``."""
    from app.model.state import resolve
    from graspbench_core.trial import run_trial

    r = resolve(data, sel)
    return run_trial(
        data.gripper(sel.gripper),
        data.gt_mesh(r.instance.obj_id),
        r.poses.T_w2o_gt,
        r.T_w2g_exec,
        r.width_m,
        record=True,
        settings=data.trial_settings(full_lift=True),  # the page's default: Whole lift ticked
    )


def _tab(page, name: str) -> None:
    """Show the panel's tab ``name`` (Grasp, Charts, Details)."""
    page.get_by_role("tab", name=name).click()


def _folder(page, name: str) -> None:
    """Open the folder ``name`` of the Details tab."""
    _tab(page, "Details")
    page.get_by_text(name, exact=True).first.click()


def _open(ctx, url: str, *, small: bool = False):
    page = ctx.new_page()
    if small:  # two software-rendered pages at once: keep the fill rate down
        page.set_viewport_size({"width": 800, "height": 500})
    page.goto(url)
    page.get_by_role("button", name="Run trial").wait_for(timeout=60_000)
    page.wait_for_function(
        "() => window.__viserMutable && window.__viserMutable.nodeRefFromName['/object_gt']",
        timeout=60_000,
    )
    return page


def _settle(page, *, min_fps: float = 8.0, timeout_s: float = 30.0) -> float:
    """Wait until the page renders at ``min_fps`` (shader compiles block it for seconds)."""
    end = time.perf_counter() + timeout_s
    fps = 0.0
    while time.perf_counter() < end:
        fps = page.evaluate(
            "() => new Promise(res => { let n = 0; const t0 = performance.now();"
            " function f() { n++; if (performance.now() - t0 < 500) requestAnimationFrame(f);"
            " else res(n / 0.5); } requestAnimationFrame(f); })"
        )
        if fps >= min_fps:
            break
    return fps


def _input_for(page, label: str):
    """The number input next to a viser slider labelled ``label``."""
    fid = page.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first
    slider = page.locator(f"[id='{fid.get_attribute('for')}']")
    return slider.locator("xpath=ancestor::div[2]").locator("input:not([type=hidden])").first


def _choose(page, label: str, option: str) -> None:
    box = page.get_by_role("combobox", name=label)
    if not box.is_visible():  # on another tab of the panel
        for tab in ("Grasp", "Details", "Charts"):
            _tab(page, tab)
            if box.is_visible():
                break
    box.click()
    page.get_by_role("option", name=option, exact=True).click()


def _set_number(page, label: str, value: float) -> None:
    box = _input_for(page, label)
    box.fill(str(value))
    box.press("Enter")


def _outcome(page) -> str:
    return page.locator("[data-outcome]").first.get_attribute("data-outcome") or ""


def _wait_outcome(page, timeout_s: float = 30.0) -> str:
    end = time.perf_counter() + timeout_s
    while time.perf_counter() < end:
        o = _outcome(page)
        if o and o != "running":
            return o
        time.sleep(0.05)
    raise AssertionError(f"no outcome label after {timeout_s} s")


def _go_default(page, data, gripper: str = GRIPPER) -> None:
    """Put the page on the first image's first instance with ``gripper`` (pages open on the
    first view worth looking at, which may be elsewhere)."""
    from app.view.panels.selection import image_label, instance_label

    image = data.images[0]
    _choose(page, "Grasp filter", "all")  # first: a filter moves the grasp into it
    _choose(page, "Estimator", data.estimators[0])
    _choose(page, "Image", image_label(*image))
    _choose(page, "Instance", instance_label(0, data.image_instances(*image)[0].obj_id))
    _choose(page, "Gripper", gripper)
    _set_number(page, "Grasp", 0)


def _dismiss_toasts(page) -> None:
    """Close the toasts (the software-rendering one) and wait until they are gone."""
    alerts = page.get_by_role("alert")
    left = alerts.count()
    for alert in alerts.all():
        close = alert.get_by_role("button")
        with contextlib.suppress(Exception):
            if close.count():  # (a slow page takes seconds to find it stable)
                close.first.click(timeout=10_000)
                left -= 1
    _wait(lambda: alerts.count() <= left, 10, "the closed toasts to leave the page")


def _shoot(page, path: Path) -> Path:
    """A screenshot of the whole page at ``path`` (look at them: tests write them), once
    the toasts are closed, the charts laid out and the 3D view drawn at the page's size."""
    _dismiss_toasts(page)
    _drawn(page)
    page.screenshot(path=str(path))
    return path


def _node(page, name: str, expr: str = "!!o"):
    """``expr`` of the three.js object of scene node ``name`` (``o``), None when absent."""
    return page.evaluate(
        f"() => {{ const o = window.__viserMutable.nodeRefFromName[{name!r}];"
        f" return o ? ({expr}) : null; }}"
    )


def _gripper_position(page):
    return page.evaluate(
        "() => { const d = window.__viserMutable.nodePoseData['/gripper_est'];"
        " return d ? Array.from(d.position) : null; }"
    )


def _wait(predicate, timeout_s: float = 30.0, what: str = "condition"):
    """Poll ``predicate`` until it returns a true value (returned) within ``timeout_s``;
    an AssertionError naming ``what`` otherwise."""
    end = time.perf_counter() + timeout_s
    value = predicate()
    while not value and time.perf_counter() < end:
        time.sleep(0.1)
        value = predicate()
    assert value, f"timed out waiting for {what}; server log tail:\n" + "".join(SERVER_LOG[-15:])
    return value


_RENDERS = """
    const m = window.__viserMutable;
    const frame = () => new Promise(res => requestAnimationFrame(res));
    // three.js calls the scene's onAfterRender at the end of every render of it: count them
    const renders = () => {
        const s = m.scene;
        if (!s.__renders) {
            const counter = { n: 0 };
            const prev = s.onAfterRender;
            s.onAfterRender = function (...a) { counter.n++; return prev.apply(this, a); };
            s.__renders = counter;
        }
        return s.__renders.n;
    };
    // the canvas runs on demand: ask for frames until ``n`` more renders have ended
    const rendered = async (n, end) => {
        const start = renders();
        while (renders() < start + n) {
            if (performance.now() > end) return false;
            if (m.requestRender) m.requestRender();
            await frame();
        }
        return true;
    };
"""

_DRAWN = (
    """async ([n, timeoutMs]) => {"""
    + _RENDERS
    + """
    const end = performance.now() + timeoutMs;
    const canvas = m.canvas || document.querySelector("canvas");
    // the canvas and the camera at the page's size (a viewport change resizes them later)
    const sized = () => {
        const ar = canvas.clientWidth / canvas.clientHeight;
        return canvas.clientWidth > 0 && Math.abs(canvas.width / canvas.height - ar) < 0.01
            && Math.abs(m.camera.aspect - ar) < 0.01;
    };
    // every shown plotly chart drawn at its box's width, and none changed for a few frames
    let changes = 0;
    const observer = new MutationObserver(records => {
        for (const r of records) {
            const el = r.target.nodeType === 1 ? r.target : r.target.parentElement;
            if (el && el.closest(".js-plotly-plot")) changes++;
        }
    });
    observer.observe(document.body,
        { subtree: true, childList: true, attributes: true, characterData: true });
    const shown = () => Array.from(document.querySelectorAll(".js-plotly-plot"))
        .filter(gd => gd.offsetParent);
    const laidOut = () => shown().every(
        gd => gd._fullLayout && Math.abs(gd._fullLayout.width - gd.clientWidth) <= 2);
    try {
        let seen = -1, still = 0;
        while (shown().length && still < 3) {
            if (performance.now() > end) return "charts still changing";
            await frame();
            if (changes === seen && laidOut()) still++;
            else { seen = changes; still = 0; }
        }
    } finally {
        observer.disconnect();
    }
    while (!sized()) {
        if (performance.now() > end) return "canvas not at the page's size";
        await frame();
    }
    return (await rendered(n, end)) ? "" : "no render";
}"""
)

_CAMERA_AT_REST = (
    """async ([n, timeoutMs]) => {"""
    + _RENDERS
    + """
    const end = performance.now() + timeoutMs;
    const pose = () => [...m.camera.position.toArray(), ...m.camera.quaternion.toArray()];
    let last = pose(), still = 0;
    while (still < n) {
        if (!(await rendered(1, end))) return null;
        const now = pose();
        still = now.every((v, i) => Math.abs(v - last[i]) < 1e-9) ? still + 1 : 0;
        last = now;
    }
    return m.camera.position.toArray();
}"""
)


def _drawn(page, renders: int = 2, timeout_s: float = 60.0) -> None:
    """Wait until what the page shows is drawn: the charts laid out and still, the 3D canvas
    at the page's size and ``renders`` renders of the scene ended after that (the first
    render of a mesh compiles its shaders: seconds in software WebGL)."""
    why = page.evaluate(_DRAWN, [renders, timeout_s * 1000])
    assert not why, f"the page was not drawn within {timeout_s:g} s: {why}"


def _camera_at_rest(page, renders: int = 3, timeout_s: float = 30.0) -> list[float]:
    """The browser camera's position once it stays put over ``renders`` renders (a
    placement, a transition or the damping after a drag are applied while rendering)."""
    pos = page.evaluate(_CAMERA_AT_REST, [renders, timeout_s * 1000])
    assert pos is not None, f"the camera did not come to rest within {timeout_s:g} s"
    return pos


def _pose(page, name: str):
    """Position and orientation (wxyz) of scene node ``name`` in the page, None when absent."""
    return page.evaluate(
        f"() => {{ const d = window.__viserMutable.nodePoseData[{name!r}];"
        " return d ? [Array.from(d.position), Array.from(d.wxyz)] : null; }"
    )


def _sync(page, until=None) -> bool:
    """A round trip through the page's server session: hide and show the GT object (a click
    dispatched to its checkbox in the View folder, shown or not: the panel stays as it is)
    and wait until the browser's scene follows each. The session applies a page's changes
    one at a time under one lock and the server sends its messages in order, so afterwards
    every earlier change of the page has reached the browser (panels, scene, camera).

    ``until``: a predicate that ends the wait early, as soon as it holds (True; the GT
    object may be left hidden); False after a whole round trip."""
    box = _mount_details(page)
    shown = box.is_checked()
    for want in (not shown, shown):
        box.dispatch_event("click")
        state = _wait(
            lambda want=want: (
                "until"
                if until is not None and until()
                else _node(page, "/object_gt", "o.visible") is want
            ),
            30,
            f"the GT object {'shown' if want else 'hidden'} (a round trip to the server)",
        )
        if state == "until":
            return True
    return False


def _mount_details(page):
    """Put the content of the panel's Details tab in the page (a tab's content is mounted
    when the tab is first shown, and stays) and show the tab shown before; returns the
    Details tab's "GT object" checkbox."""
    box = page.get_by_role("checkbox", name="GT object", include_hidden=True)
    if not box.count():
        shown = page.get_by_role("tab", selected=True).first.inner_text().strip()
        _tab(page, "Details")
        box.wait_for(state="attached", timeout=30_000)
        _tab(page, shown)
    return box


def _serving(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


def test_run_trial_streams_phases_and_matches_direct_call(demo_server, demo_data, browser):
    # a grasp that gets past closing (lift / hold), found with the trial function itself
    sel = _default_selection(demo_data, gripper=GRIPPER)
    picked = None
    for g in range(40):
        res = _direct(demo_data, sel.with_(grasp=g))
        if res.phase in ("lift", "hold"):
            picked = (g, res)
            break
    assert picked is not None, "no candidate reaches the lift among the first 40"
    grasp, direct = picked

    t0 = time.perf_counter()
    page = _open(browser, demo_server)
    _go_default(page, demo_data)
    page.get_by_text(re.compile(r"grasp \*?\*?0\*?\*? of")).first.wait_for(timeout=30_000)
    _set_number(page, "Grasp", grasp)
    page.get_by_text(f"grasp {grasp} of", exact=False).first.wait_for(timeout=30_000)
    _choose(page, "Speed", "0.1x")
    _settle(page)
    t_setup = time.perf_counter() - t0
    page.get_by_role("button", name="Run trial").click()
    phases: list[str] = []
    positions: list[tuple] = []
    outcome = ""
    end = time.perf_counter() + 40
    while time.perf_counter() < end:
        ph = page.locator("[data-phase]").first.get_attribute("data-phase") or ""
        if ph and (not phases or phases[-1] != ph):
            phases.append(ph)
        pos = _gripper_position(page)
        if pos is not None:
            positions.append(tuple(np.round(pos, 5)))
        outcome = _outcome(page)
        text = page.locator("[data-phase]").first.inner_text()
        m = re.search(r"frame (\d+)/(\d+)", text)
        if outcome not in ("", "running") and m and m[1] == m[2]:
            break
        time.sleep(0.05)
    print(f"page setup {t_setup:.1f} s; run + replay {time.perf_counter() - t0 - t_setup:.1f} s")
    assert outcome == direct.outcome
    order = ["spawn", "approach", "close", "lift", "hold"]
    seen = [p for p in phases if p in order]
    # the label streamed the phases in protocol order (a loaded machine may skip a short one
    # between two polls) ...
    assert len(set(seen)) >= 2, phases
    assert [order.index(p) for p in seen] == sorted(order.index(p) for p in seen)
    # ... and the phase strip lists every phase the trial went through
    marks = page.locator("[data-phase-marks]").first.get_attribute("data-phase-marks") or ""
    assert {"close", "lift"} <= set(marks.split(",")), (marks, phases)
    assert len(set(positions)) >= 3, "the gripper node did not move while streaming"
    # the page ends on the last recorded TCP position (read after the last frame's label:
    # the pose sample inside the loop may predate the frame that ended it)
    expected = direct.recording.T_w2g[-1][:3, 3]
    final = _gripper_position(page)
    deadline = time.perf_counter() + 5
    while not np.allclose(final, expected, atol=1e-4) and time.perf_counter() < deadline:
        time.sleep(0.1)
        final = _gripper_position(page)
    np.testing.assert_allclose(final, expected, atol=1e-4)

    # export the replay: the browser downloads a zip; its player also runs from a plain HTTP
    # server (the page-without-server case: test_export_downloads_a_zip_that_plays_from_disk)
    _folder(page, "Export")
    with page.expect_download(timeout=60_000) as dl:
        page.get_by_role("button", name="Export replay").click()
    assert dl.value.suggested_filename.endswith(".zip")
    text = page.locator("[data-export]").first.inner_text()
    folder = Path(re.search(r"kept on the server in (\S+?)\.?$", text.strip())[1])
    assert (folder / "recording.viser").is_file() and (folder / "index.html").is_file()
    page.close()
    port = _free_port()
    http = subprocess.Popen(
        [sys.executable, "-m", "http.server", str(port), "-d", str(folder), "--bind", "127.0.0.1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        _wait(lambda: http.poll() is not None or _serving(port), 30, "the HTTP server")
        assert http.poll() is None, "the HTTP server of the export exited"
        replay = browser.new_page()
        replay.goto(f"http://127.0.0.1:{port}/open.html")
        replay.wait_for_function(
            "() => window.__viserMutable && window.__viserMutable.nodeRefFromName['/object_gt']"
            " && window.__viserMutable.nodePoseData['/gripper_est']",
            timeout=60_000,
        )
        seen = set()
        end = time.perf_counter() + 20
        while time.perf_counter() < end and len(seen) < 2:
            seen.add(tuple(np.round(_gripper_position(replay), 5)))
            time.sleep(0.05)
        assert len(seen) >= 2, "the exported replay does not move the gripper"
        replay.close()
    finally:
        http.terminate()


def test_screenshot_shows_green_gt_and_red_estimate(demo_server, demo_data, browser, tmp_path):
    page = _open(browser, demo_server)
    _go_default(page, demo_data)
    _sync(page)  # the selection drawn: the estimate's pose below is the selection's
    _folder(page, "What-if pose error")
    est = _pose(page, "/object_est")
    _set_number(page, "tx (mm)", 45)
    page.get_by_text("45.0 mm").first.wait_for(timeout=30_000)  # te in the pose errors
    _wait(lambda: _pose(page, "/object_est") != est, 30, "the red estimate moved by tx")
    _dismiss_toasts(page)  # the software-rendering toast
    _drawn(page)  # the moved red object drawn (its shaders compiled)
    shot = tmp_path / "inspector.png"
    page.locator("canvas").first.screenshot(path=str(shot))
    from PIL import Image

    rgb = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    green = (g > r + 40) & (g > b + 40)
    red = (r > g + 60) & (r > b + 60)
    assert green.sum() > 300, f"{green.sum()} green pixels"
    assert red.sum() > 300, f"{red.sum()} red pixels"
    page.close()


def test_two_pages_get_independent_trials(demo_server, demo_data, browser):
    sel = _default_selection(demo_data, gripper=GRIPPER)
    outcomes: dict[str, int] = {}
    for g in range(60):
        outcomes.setdefault(_direct(demo_data, sel.with_(grasp=g)).outcome, g)
        if len(outcomes) >= 2:
            break
    assert len(outcomes) >= 2, "need two grasps with different outcomes"
    (oa, ga), (ob, gb) = list(outcomes.items())[:2]
    t0 = time.perf_counter()
    a, b = _open(browser, demo_server, small=True), _open(browser, demo_server, small=True)
    t1 = time.perf_counter()
    for page, g in ((a, ga), (b, gb)):
        _go_default(page, demo_data)
        page.get_by_text(re.compile(r"grasp \*?\*?0\*?\*? of")).first.wait_for(timeout=30_000)
        _set_number(page, "Grasp", g)
        page.get_by_text(f"grasp {g} of", exact=False).first.wait_for(timeout=30_000)
    _settle(a, min_fps=4)
    _settle(b, min_fps=4)
    print(f"open {t1 - t0:.1f} s, select + settle {time.perf_counter() - t1:.1f} s")
    a.get_by_role("button", name="Run trial").click()
    b.get_by_role("button", name="Run trial").click()
    assert _wait_outcome(a, 60) == oa
    assert _wait_outcome(b, 60) == ob
    # a round trip through each page's session after both trials ended: anything the other
    # trial sent to a page would have arrived before it
    _sync(a)
    _sync(b)
    assert _outcome(a) == oa and _outcome(b) == ob  # neither page saw the other's trial
    a.close()
    b.close()


def _context_nodes(page) -> list[str]:
    # a removed node's entry stays, set to null by React's ref callback on unmount
    return page.evaluate(
        "() => Object.entries(window.__viserMutable.nodeRefFromName)"
        ".filter(([n, ref]) => ref && n.startsWith('/context/') && n.split('/').length === 3)"
        ".map(([n]) => n).sort()"
    )


def test_scene_graph_holds_every_instance_once_after_switches(demo_server, demo_data, browser):
    """In the page: after switching instances, the browser's scene graph has
    one grey context node per other instance of the image (none twice, none missing)."""
    from app.view.panels.selection import instance_label

    image = demo_data.images[0]
    insts = demo_data.image_instances(*image)
    assert len(insts) >= 3
    page = _open(browser, demo_server)
    _go_default(page, demo_data)
    try:
        for k in (1, 2, 0):
            _choose(page, "Instance", instance_label(k, insts[k].obj_id))
            want = sorted(f"/context/inst{i.inst}_obj{i.obj_id}" for i in insts if i.inst != k)
            end = time.perf_counter() + 20
            got = _context_nodes(page)
            while got != want and time.perf_counter() < end:
                time.sleep(0.1)
                got = _context_nodes(page)
            assert got == want, (k, got)
    finally:
        page.close()


RHO = re.compile(r"ρ (= -?\d\.\d\d \(n=\d+\)|needs 3|undefined)")
VIEWPORTS = ((1400, 900), (1024, 700))
"""The two window sizes every screenshot of the inspector is taken at."""


def _both_sizes(page, tmp_path: Path, name: str) -> list[Path]:
    out = []
    for w, h in VIEWPORTS:
        page.set_viewport_size({"width": w, "height": h})
        out.append(_shoot(page, tmp_path / f"{name}-{w}x{h}.png"))
    print("screenshots:", *out)
    return out


def _grasp_info(page) -> str:
    return page.get_by_text(re.compile(r"(pass the filter|no grasp passes)")).first.inner_text()


def test_first_view_opens_on_grasps_that_fail_at_the_estimate(demo_server, browser, tmp_path):
    """A new page opens (or, while the scout still looks, moves) on an instance and
    gripper whose grasps hold at the GT pose and fail at the estimate; the filter is filled
    without a click."""
    page = _open(browser, demo_server)
    try:
        page.get_by_text("First view:", exact=False).first.wait_for(timeout=240_000)
        info = page.get_by_text("First view:", exact=False).first.inner_text()
        m = re.search(r"(\d+) of (\d+) grasps that hold at the GT pose fail at the estimate", info)
        assert m and 1 <= int(m[1]) <= int(m[2]), info
        combo = page.get_by_role("combobox", name="Grasp filter")
        _wait(lambda: combo.input_value() == "gt success -> est fail", what="the filter")

        def filled() -> str:
            t = _grasp_info(page)
            return t if "pass the filter" in t else ""

        text = _wait(filled, what="grasps")
        n = int(re.search(r"\((\d+) pass the filter\)", text)[1])
        assert n == int(m[1]), (text, info)
        assert "gt: success" in text and "est: success" not in text
        _both_sizes(page, tmp_path, "first-view")
    finally:
        page.close()


def test_view_toggles_legend_error_line_wireframe_and_camera(
    demo_server, demo_data, browser, tmp_path
):
    """The GT / EST labels and the labelled error line are in the scene; the GT toggle
    hides the GT object, "GT drawn as" wireframe draws it so; a selection change frames the
    camera until the user moves it, then keeps it; "Frame the grasp" moves it."""
    page = _open(browser, demo_server)
    try:
        _go_default(page, demo_data)
        _wait(lambda: _node(page, "/error_line"), what="the error line")
        for name in ("/error_label", "/object_gt/label", "/object_est/label"):  # HTML labels
            _wait(
                lambda name=name: page.evaluate(
                    f"() => {name!r} in window.__viserMutable.nodeRefFromName"
                ),
                what=name,
            )
        # (viser draws labels on its 2D canvas, not as DOM text: the screenshots show them)
        assert page.locator("[data-legend]").count() == 1
        _folder(page, "View")
        page.get_by_role("checkbox", name="GT object").click()
        _wait(lambda: _node(page, "/object_gt", "o.visible") is False, what="GT hidden")
        page.get_by_role("checkbox", name="GT object").click()
        _wait(lambda: _node(page, "/object_gt", "o.visible") is True, what="GT shown")
        _choose(page, "GT drawn as", "wireframe")
        wire = "(() => { let w = false; o.traverse(c => { if (c.material && c.material.wireframe)"
        wire += " w = true; }); return w; })()"
        _wait(lambda: _node(page, "/object_gt", wire) is True, what="wireframe")
        cam = "() => window.__viserMutable.camera.position.toArray()"
        _tab(page, "Grasp")
        before = page.evaluate(cam)
        # another grasp (far from grasp 0: the next ones share its contacts, turned about the
        # closing axis, and so its framing): the view frames it
        _set_number(page, "Grasp", 60)
        _wait(lambda: not np.allclose(page.evaluate(cam), before, atol=1e-3), what="re-framed")
        follow = page.get_by_role("checkbox", name="Re-frame on selection change")

        def orbit_until_the_page_lets_go() -> bool:
            box = page.locator("canvas").first.bounding_box()
            x, y = box["x"] + box["width"] / 3, box["y"] + box["height"] / 2
            page.mouse.move(x, y)
            page.mouse.down()
            page.mouse.move(x + 120, y + 30, steps=6)  # the user orbits the camera
            page.mouse.up()
            _tab(page, "Details")
            off = not follow.is_checked()
            _tab(page, "Grasp")
            return off

        _wait(orbit_until_the_page_lets_go, what="re-framing off after the user moved")
        before = _camera_at_rest(page)  # the orbit's damping ended
        _set_number(page, "Grasp", 0)
        page.get_by_text(re.compile(r"grasp \*?\*?0\*?\*? of")).first.wait_for(timeout=30_000)
        _sync(page)  # everything the selection change sent is in the browser
        assert np.allclose(_camera_at_rest(page), before, atol=1e-6)  # the camera stayed
        _tab(page, "Details")
        page.get_by_role("button", name="Frame the grasp").click()
        _wait(lambda: not np.allclose(page.evaluate(cam), before, atol=1e-3), what="framing")
        _both_sizes(page, tmp_path, "view")
    finally:
        page.close()


def test_replay_quarter_speed_phase_marks_story_and_stale_outcome(
    demo_server, demo_data, browser, tmp_path
):
    """0.25x by default; "Pause on first contact" stops the replay at the touch;
    the timeline's phase strip lists the phases and "next phase" jumps; the panel states what
    happened with numbers; a grasp change marks the outcome as the previous grasp's."""
    sel = _default_selection(demo_data, gripper=GRIPPER)
    grasp = next(
        (g for g in range(40) if _direct(demo_data, sel.with_(grasp=g)).phase in ("lift", "hold")),
        None,
    )
    assert grasp is not None, "no candidate reaches the lift among the first 40"
    page = _open(browser, demo_server)
    try:
        _go_default(page, demo_data)
        _set_number(page, "Grasp", grasp)
        page.get_by_text(f"grasp {grasp} of", exact=False).first.wait_for(timeout=30_000)
        assert page.get_by_role("combobox", name="Speed").input_value() == "0.25x"
        page.get_by_role("checkbox", name="Pause on first contact").click()
        page.get_by_role("button", name="Run trial").click()
        assert _wait_outcome(page, 60) in ("success", "slipped")
        phase = page.locator("[data-phase]").first

        # paused at the first touch: the frame counter stops before the end
        def paused() -> str:
            a = phase.inner_text()
            time.sleep(0.6)
            return a if a == phase.inner_text() and "frame" in a else ""

        at = _wait(paused, 60, "the pause at first contact")
        k, n = map(int, re.search(r"frame (\d+)/(\d+)", at).groups())
        assert k < n and phase.get_attribute("data-phase") in ("approach", "close"), at
        assert _node(page, "/contacts", "o.visible") is True  # the touch, in orange
        marks = page.locator("[data-phase-marks]").first.get_attribute("data-phase-marks")
        order = marks.split(",")
        assert {"close", "lift"} <= set(order), marks
        here = phase.get_attribute("data-phase")
        page.get_by_role("button", name="next phase ▶").click()
        want = order[order.index(here) + 1]
        _wait(lambda: phase.get_attribute("data-phase") == want, what=f"phase {want}")
        story = page.get_by_text("What happened", exact=False).first
        story.wait_for(timeout=10_000)
        body = page.locator("text=first touch").first.inner_text()
        assert re.search(r"first touch: .+ at t = \d+\.\d\d s", body), body
        assert page.get_by_text(re.compile(r"\d+\.\d mm")).count() > 0  # per-phase motion
        _both_sizes(page, tmp_path, "replay")
        page.get_by_role("button", name="next ▶").first.click()  # another grasp
        stale = page.locator("[data-stale-outcome]").first
        stale.wait_for(timeout=10_000)
        assert stale.get_attribute("data-stale-outcome") in ("success", "slipped")
        assert _outcome(page) == ""
        # a collision (the Franka's unfiltered candidates on this pitcher base): the part and
        # depth in the panel, the deepest point in magenta in the view
        _choose(page, "Gripper", "franka")
        page.get_by_role("button", name="Run trial").click()
        assert _wait_outcome(page, 60) == "collision"
        page.get_by_text(re.compile(r"penetrating: .+, \d+\.\d mm deep")).first.wait_for(
            timeout=10_000
        )
        _wait(lambda: _node(page, "/penetration"), what="the penetration mark")
        _shoot(page, tmp_path / "collision-1024x700.png")
    finally:
        page.close()


def test_overlay_turns_gt_translucent_with_a_colour_bar_in_the_view(
    demo_server, demo_data, browser, tmp_path
):
    """A reconstruction overlay shows with its colour bar beside the object and
    the GT object turns translucent by itself (a shrunk reconstruction stays visible)."""
    page = _open(browser, demo_server)
    try:
        _go_default(page, demo_data)
        _folder(page, "Reconstruction overlay")
        method = sorted(demo_data.recon_dirs)[0]
        _choose(page, "Overlay", method)
        _wait(lambda: _node(page, "/recon_overlay"), 60, "the overlay")
        _wait(lambda: _node(page, "/overlay_colorbar"), what="the colour bar")
        for name in ("/overlay_colorbar_low", "/overlay_colorbar_high"):
            assert page.evaluate(f"() => {name!r} in window.__viserMutable.nodeRefFromName")
        opaque = "(() => { let t = 1; o.traverse(c => { if (c.material && c.material.opacity"
        opaque += " !== undefined) t = Math.min(t, c.material.opacity); }); return t; })()"
        _wait(lambda: (_node(page, "/object_gt", opaque) or 1) < 0.5, what="a translucent GT")
        page.get_by_text("distance to GT over the surface", exact=False).first.wait_for(
            timeout=10_000
        )
        plots = page.locator(".js-plotly-plot")  # the distances' histogram
        _wait(lambda: plots.count() >= 1, 60, "the histogram")
        _choose(page, "Colour range", "fixed 5 mm")
        page.get_by_text("fixed)", exact=False).first.wait_for(timeout=10_000)
        _both_sizes(page, tmp_path, "overlay")
    finally:
        page.close()


def test_charts_open_expanded_and_answer_without_console_errors(demo_server, browser, tmp_path):
    """At both window sizes: the charts panel opens expanded with S_est against each
    pose error (six panels, rho to 2 decimals) from every known row, and the page logs no
    console error."""
    from graspbench_core.grippers.spec import gripper_facts

    for w, h in VIEWPORTS:
        page = browser.new_page()
        page.set_viewport_size({"width": w, "height": h})
        errors: list[str] = []
        page.on(
            "console", lambda m, errors=errors: errors.append(m.text) if m.type == "error" else None
        )
        page.on("pageerror", lambda e, errors=errors: errors.append(str(e)))
        page.goto(demo_server)
        page.get_by_role("button", name="Run trial").wait_for(timeout=60_000)
        try:
            _tab(page, "Charts")
            page.get_by_role("button", name="Show charts").click()
            plots = page.locator(".js-plotly-plot")
            _wait(lambda plots=plots: plots.count() >= 3, 60, "three charts")
            titles = _wait(
                lambda page=page: page.get_by_text(RHO).count(),
                60,
                "six rho titles",
            )
            assert titles >= 6
            box = plots.first.bounding_box()
            assert box is not None and box["width"] > 300 and box["height"] > 200  # expanded
            worst = page.get_by_role("combobox", name="Worst cases")
            assert worst.count() == 1
            # new figures while plotly still lays out the previous ones (selection changes,
            # rows arriving): the case that made plotly.js throw
            _mount_details(page)  # its Info folder names the page's gripper
            for gripper in ("franka", "robotiq_3f", "robotiq_2f_85"):
                _choose(page, "Gripper", gripper)
                shown = f"Gripper {gripper_facts(gripper).display_name}:"  # the Info folder
                _wait(
                    lambda page=page, shown=shown: page.get_by_text(shown).count(),
                    30,
                    f"the page on {gripper}",
                )
            _sync(page)  # the last selection's charts sent, or due within 1 s
            _tab(page, "Charts")
            _wait(
                lambda plots=plots: ", robotiq_2f_85" in " ".join(plots.all_inner_texts()),
                30,
                "the charts of the last gripper",
            )
            _shoot(page, tmp_path / f"charts-{w}x{h}.png")
            assert not errors, errors
        finally:
            page.close()


def test_export_downloads_a_zip_that_plays_from_disk(demo_server, demo_data, browser, tmp_path):
    """Export replay sends a zip to the browser; its replay.html plays from disk
    (file://, no server)."""
    import zipfile

    page = _open(browser, demo_server)
    try:
        _go_default(page, demo_data)
        page.get_by_role("button", name="Run trial").click()
        _wait_outcome(page, 60)
        label = page.locator("[data-outcome]").first.inner_text()  # the reason tells the story
        stories = ("pushed away", "held:", "dropped:", "collision:", "touched, not", "nothing")
        assert any(x in label for x in stories), label
        _folder(page, "Export")
        with page.expect_download(timeout=60_000) as dl:
            page.get_by_role("button", name="Export replay").click()
        archive = tmp_path / dl.value.suggested_filename
        dl.value.save_as(archive)
    finally:
        page.close()
    with zipfile.ZipFile(archive) as z:
        z.extractall(tmp_path / "unzipped")
    (html_file,) = (tmp_path / "unzipped").glob("*/replay.html")
    # the server-rendered videos, and the page's caption with the outcome and the legend
    assert (html_file.parent / "replay.mp4").stat().st_size > 5_000
    assert (html_file.parent / "replay.gif").stat().st_size > 5_000
    page_text = html_file.read_text()
    assert 'data-caption="1"' in page_text and 'data-legend="compact"' in page_text
    replay = browser.new_page()
    replay.set_viewport_size({"width": 1024, "height": 700})
    try:
        replay.goto(html_file.as_uri())
        replay.wait_for_function(
            "() => window.__viserMutable && window.__viserMutable.nodeRefFromName['/object_gt']"
            " && window.__viserMutable.nodePoseData['/gripper_est']",
            timeout=60_000,
        )
        caption = replay.locator("[data-caption]").first
        assert caption.is_visible() and "Outcome:" in caption.inner_text()
        _shoot(replay, tmp_path / "export-from-disk.png")
    finally:
        replay.close()


def test_a_tab_closing_mid_evaluation_logs_one_info_line(demo_server, demo_data, browser):
    """A page that closes while its selection's outcomes are computed in the
    background stops that evaluation with one info line in the server log, no traceback."""
    from app.view.panels.selection import image_label

    page = _open(browser, demo_server)
    start = len(SERVER_LOG)
    # the grasp list's hint (the Evaluate folder's text says "computed in the background" too)
    computing = page.get_by_text("are being computed in the background", exact=False)
    choices = [("Grasp filter", "gt success -> est fail")]  # empty while computing
    for image in demo_data.images[-6:]:
        choices.append(("Image", image_label(*image)))
        choices += [("Gripper", gripper) for gripper in ("wsg_32", "ezgripper", "sawyer")]
    found = False
    try:
        # a selection whose outcomes are unknown: the page starts computing them. After each
        # choice: the page says so, or a round trip shows the page on it without computing
        # (the next choice starts from a page that computes nothing)
        for label, option in choices:
            _choose(page, label, option)
            if _sync(page, until=computing.count):
                found = True
                break
        assert found, "every selection tried was already known"
    finally:
        page.close()
    end = time.perf_counter() + 60
    while time.perf_counter() < end and not any(
        "nobody follows it any more" in x for x in SERVER_LOG[start:]
    ):
        time.sleep(0.2)
    log = SERVER_LOG[start:]
    assert any("INFO" in x and "nobody follows it any more" in x for x in log), log[-20:]
    assert not any("Traceback" in x or "ERROR" in x for x in log), log[-40:]


_PROJECT = """(name) => {
    const o = window.__viserMutable.nodeRefFromName[name];
    if (!o) return null;
    const cam = window.__viserMutable.camera;
    const v = o.getWorldPosition(o.position.clone());
    v.project(cam);
    return [v.x, v.y, v.z];
}"""

_PROJECT_CHILD = """([parent, child]) => {
    const o = window.__viserMutable.nodeRefFromName[parent];
    const d = window.__viserMutable.nodePoseData[child];
    if (!o || !d) return null;
    const v = o.position.clone().set(d.position[0], d.position[1], d.position[2]);
    o.localToWorld(v);
    v.project(window.__viserMutable.camera);
    return [v.x, v.y, v.z];
}"""

_OPACITIES = """(prefix) => {
    const out = [];
    for (const [name, o] of Object.entries(window.__viserMutable.nodeRefFromName)) {
        if (!name.startsWith(prefix) || !o) continue;
        o.traverse(c => {
            if (c.material) out.push([name, c.material.transparent ? c.material.opacity : 1]);
        });
    }
    return out;
}"""


def test_the_first_view_shows_the_grasp_at_a_glance(demo_server, browser, tmp_path):
    """At 1400x900 and 1024x700, without scrolling or moving the camera: Run trial, the outcome
    and the legend on screen; the 3D view keeps at least 60 % of the width; the object and the
    gripper inside the camera's frustum and the other objects faded (translucent: they cannot
    hide the grasp); the world axes off; the GT and EST labels apart."""
    for w, h in VIEWPORTS:
        page = browser.new_page()
        page.set_viewport_size({"width": w, "height": h})
        try:
            page.goto(demo_server)
            page.get_by_role("button", name="Run trial").wait_for(timeout=60_000)
            page.get_by_text("First view:", exact=False).first.wait_for(timeout=240_000)
            _wait(lambda page=page: _node(page, "/gripper_est", "o.visible"), 60, "gripper")
            known = page.locator('[data-known-gt="success"]').first
            known.wait_for(timeout=60_000)  # the grasp holds at GT and fails at the estimate
            assert known.get_attribute("data-known-est") not in ("", "success")
            for what in (
                page.get_by_role("button", name="Run trial"),
                page.locator("[data-outcome]").first,
                known,
                page.locator('[data-legend="compact"]').first,
            ):
                box = what.bounding_box()
                assert box is not None and what.is_visible()
                assert box["y"] >= 0 and box["y"] + box["height"] <= h, (w, h, box)
            panel = page.get_by_role("tab", name="Grasp").bounding_box()
            assert panel["x"] >= 0.6 * w, f"3D view {panel['x']:.0f} of {w} px wide"
            # the framing (sent with the gripper) applied: the camera comes to rest there
            _camera_at_rest(page)
            for name in ("/object_gt", "/gripper_est"):
                x, y, z = page.evaluate(_PROJECT, name)
                assert abs(x) < 1 and abs(y) < 1 and -1 < z < 1, (name, x, y, z)
                # and left of the panel: in the part of the canvas one sees
                assert (x + 1) / 2 * w < panel["x"], (name, x)
            faded = page.evaluate(_OPACITIES, "/context/")
            assert faded and all(op < 0.5 for _, op in faded), faded
            assert _node(page, "/world_axes", "o.visible") is False
            gt = page.evaluate(_PROJECT_CHILD, ["/object_gt", "/object_gt/label"])
            est = page.evaluate(_PROJECT_CHILD, ["/object_est", "/object_est/label"])
            a, b = (np.array(p[:2]) * [w / 2, h / 2] for p in (gt, est))
            assert np.linalg.norm(a - b) > 60, (a, b)  # labels do not sit on each other
            _shoot(page, tmp_path / f"glance-{w}x{h}.png")
        finally:
            page.close()


def test_what_if_mode_and_the_tolerance_sweep_curve(demo_server, demo_data, browser, tmp_path):
    """The sliders start at the estimate's error; moving one turns what-if mode on and leaves
    the Estimator dropdown alone; the tolerance sweep draws outcome against error."""
    page = _open(browser, demo_server)
    try:
        estimator = page.get_by_role("combobox", name="Estimator").input_value()
        _folder(page, "What-if pose error")
        tx = _input_for(page, "tx (mm)")
        _wait(lambda: float(tx.input_value() or 0) != 0.0, 30, "sliders at the estimate's error")
        page.get_by_role("button", name="Tolerance sweep").click()
        status = page.get_by_text(re.compile(r"(holds up to|holds over|fails even)")).first
        status.wait_for(timeout=120_000)
        plots = page.locator(".js-plotly-plot")
        _wait(lambda: plots.count() >= 1, 60, "the sweep's plot")
        assert "Tolerance along" in plots.first.inner_text()
        _set_number(page, "tx (mm)", float(tx.input_value()) + 5.0)
        mode = page.get_by_role("checkbox", name="What-if mode")
        _wait(mode.is_checked, 30, "what-if mode on")
        _tab(page, "Grasp")
        page.get_by_text("What-if mode", exact=False).first.wait_for(timeout=10_000)
        assert page.get_by_role("combobox", name="Estimator").input_value() == estimator
        _tab(page, "Details")
        page.get_by_role("button", name="Reset to the estimate").click()
        _wait(lambda: not mode.is_checked(), 30, "what-if mode off")
        _both_sizes(page, tmp_path, "sweep")
    finally:
        page.close()


def test_the_demo_charts_fill_from_the_background_results(demo_server, browser, tmp_path):
    """The demo's gt->gt results computed once in the background (at this server's
    first start on a fresh cache: the charts say how far along it is) fill every chart of the
    first view: six rho panels over at least 3 points each, without evaluating by hand."""
    page = browser.new_page()
    page.set_viewport_size({"width": 1400, "height": 900})
    try:
        page.goto(demo_server)
        page.get_by_role("button", name="Run trial").wait_for(timeout=60_000)
        page.get_by_text("First view:", exact=False).first.wait_for(timeout=240_000)
        _tab(page, "Charts")
        page.get_by_role("button", name="Show charts").click()
        note = page.get_by_text(re.compile(r"demo results: (complete|computing|the background)"))
        note.first.wait_for(timeout=60_000)  # how far along, or done
        page.get_by_text("demo results: complete", exact=False).first.wait_for(timeout=480_000)
        full = re.compile(r"ρ = -?\d\.\d\d \(n=(\d+)\)")
        titles: list[str] = []

        def six_full_panels() -> bool:
            texts = page.locator(".js-plotly-plot").first.inner_text()
            titles[:] = [t for t in texts.splitlines() if "ρ" in t]
            ns = [int(n) for n in full.findall(texts)]
            return len(ns) >= 6 and min(ns) >= 3

        try:
            _wait(six_full_panels, 60, "six rho panels over >= 3 points")
        except AssertionError as exc:
            raise AssertionError(f"{exc}\nthe panels' titles: {titles}") from None
        _shoot(page, tmp_path / "charts-full-1400x900.png")
    finally:
        page.close()

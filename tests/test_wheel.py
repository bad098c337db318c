"""An installed wheel (not the source checkout) runs a trial and exports a replay.

Builds the wheel, installs it into a fresh venv outside the source tree (its dependencies come
from the test environment's site-packages through a path file, without the editable install's
finder), and exports a replay there: ``static/`` must travel as package data.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # builds and installs a wheel: not in the fast tier

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent(
    """
    import sys
    from pathlib import Path

    import app, graspbench_core
    for mod in (app, graspbench_core):
        assert "site-packages" in mod.__file__ and not mod.__file__.startswith(sys.argv[3]), mod

    from app.model.data import InspectorData
    from app.view.export import export_replay
    from graspbench_core.grippers.display import GripperDisplay
    from app.workers.jobs import frames_from_recording
    from app.model.state import Selection, resolve
    from graspbench_core.trial import run_trial

    ycbv, grippers, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[4])
    results = ycbv.parent / "pose_results" / "gdrnppso_ycbv-test.csv"
    data = InspectorData(ycbv, results=[results], grippers_dir=grippers, n_candidates=4)
    sel = Selection(image=(54, 1), gripper="franka", estimator="gdrnppso", condition="gt->gt")
    r = resolve(data, sel)
    spec = data.gripper("franka")
    res = run_trial(spec, data.gt_mesh(r.instance.obj_id), r.poses.T_w2o_gt, r.T_w2g_exec,
                    r.width_m, record=True)
    folder = export_replay(out, data=data, resolved=r, frames=frames_from_recording(res.recording),
                           display=GripperDisplay(spec), outcome=res.outcome)
    print(folder)
    """
)


@pytest.mark.slow
def test_an_installed_wheel_exports_a_replay(tmp_path, ycbv_dir, grippers_dir):
    # built from a copy, so the build leaves nothing in the checkout
    src = tmp_path / "src"
    junk = shutil.ignore_patterns(".venv", ".git", "build", "dist", "*.egg-info", "__pycache__")
    shutil.copytree(ROOT, src, ignore=junk)
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(src)],
        check=True,
        cwd=tmp_path,
    )
    (wheel,) = wheels.glob("graspbench-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()
    )  # fmt: skip
    # the dependencies from this environment (a plain path: its .pth files, among them the
    # editable install's finder, are not run), the package from the wheel
    (site / "_graspbench_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    pip = [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site)]
    subprocess.run([*pip, str(wheel)], check=True)
    (tmp_path / "export_one.py").write_text(SCRIPT)
    args = [str(ycbv_dir), str(grippers_dir), str(ROOT), str(tmp_path / "x")]
    out = subprocess.run(
        [str(py), "export_one.py", *args], capture_output=True, text=True, cwd=tmp_path, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    folder = Path(out.stdout.strip().splitlines()[-1])
    assert (folder / "recording.viser").stat().st_size > 10_000
    assert (folder / "index.html").stat().st_size > 100_000
    assert (folder / "open.html").read_bytes() == (ROOT / "static" / "open.html").read_bytes()

"""``graspbench data fetch``: download, resume, verify, atomic extract (loopback server only).

Every archive is built here, in ``tmp_path``, and served by an ``http.server`` on 127.0.0.1
(port 0): the tests never touch the internet.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import socket
import tarfile
import threading
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest
import trimesh

from graspbench_core.bop.models_info import ModelInfo, write_models_info
from graspbench_core.cli.fetch_cmd import register_fetch
from graspbench_core.fetch import (
    DOWNLOADS_DIRNAME,
    GRIPPER_ASSET_FOLDERS,
    MARKER_NAME,
    ArchiveError,
    ChecksumError,
    DownloadError,
    FetchProgress,
    download,
    fetch,
)
from graspbench_core.grippers import GRIPPER_NAMES, check_urdf_meshes

# ---------------------------------------------------------------------------------------------
# Loopback HTTP server
# ---------------------------------------------------------------------------------------------


@dataclass
class ServerState:
    files: dict[str, bytes] = field(default_factory=dict)
    support_range: bool = True
    interrupt_after: int | None = None
    """Close the connection after this many body bytes ..."""
    interrupt_requests: int = 0
    """... for this many requests (then serve normally)."""
    requests: list[dict] = field(default_factory=list)
    headers: dict[str, dict[str, str]] = field(default_factory=dict)
    """More response headers per path (a ``Link`` to the next page)."""
    lock: threading.Lock = field(default_factory=threading.Lock)


class _Handler(BaseHTTPRequestHandler):
    state: ServerState

    def log_message(self, format: str, *args: object) -> None:  # quiet
        pass

    def do_GET(self) -> None:
        st = self.server.state  # type: ignore[attr-defined]
        rng = self.headers.get("Range")
        if_range = self.headers.get("If-Range")
        body = st.files.get(self.path)
        with st.lock:
            rec = {"path": self.path, "range": rng, "if_range": if_range, "status": None}
            st.requests.append(rec)
            interrupt = st.interrupt_requests > 0 and st.interrupt_after is not None
            if interrupt:
                st.interrupt_requests -= 1
        if body is None:
            rec["status"] = 404
            self.send_error(404, "Not Found")
            return
        etag = '"' + hashlib.sha256(body).hexdigest()[:16] + '"'
        start = 0
        status = 200
        if rng and st.support_range and (if_range is None or if_range == etag):
            start = int(rng.split("=")[1].split("-")[0])
            if start >= len(body):
                rec["status"] = 416
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(body)}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            status = 206
        payload = body[start:]
        rec["status"] = status
        self.send_response(status)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(payload)))
        self.send_header("ETag", etag)
        if st.support_range:
            self.send_header("Accept-Ranges", "bytes")
        if status == 206:
            self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
        for name, value in st.headers.get(self.path, {}).items():
            self.send_header(name, value)
        self.end_headers()
        if interrupt:
            self.wfile.write(payload[: st.interrupt_after])
            self.wfile.flush()
            self.close_connection = True
            self.connection.shutdown(socket.SHUT_RDWR)
            return
        self.wfile.write(payload)


class Server:
    def __init__(self) -> None:
        self.state = ServerState()
        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
        self.httpd.daemon_threads = True
        self.httpd.state = self.state  # type: ignore[attr-defined]
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.05,), daemon=True)
        self.thread.start()

    def serve(self, path: str, data: bytes) -> str:
        self.state.files[path] = data
        return self.url(path)

    def url(self, path: str) -> str:
        host, port = self.httpd.server_address[:2]
        return f"http://{host}:{port}{path}"

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(timeout=5)


@pytest.fixture()
def server() -> Iterator[Server]:
    s = Server()
    try:
        yield s
    finally:
        s.close()


FAST = {"timeout_s": 5.0, "retry_wait_s": 0.0}

# ---------------------------------------------------------------------------------------------
# Archives built by the tests
# ---------------------------------------------------------------------------------------------

BOX_SIZES_MM = {1: (40.0, 60.0, 80.0), 2: (30.0, 30.0, 100.0), 3: (50.0, 20.0, 10.0)}


def _box_ply(size_mm: tuple[float, float, float]) -> bytes:
    return trimesh.creation.box(extents=size_mm).export(file_type="ply")


def _models_info_bytes(tmp_path: Path) -> bytes:
    infos = {}
    for obj_id, size in BOX_SIZES_MM.items():
        s = np.asarray(size) / 1000.0
        infos[obj_id] = ModelInfo(
            obj_id=obj_id,
            diameter_m=float(np.linalg.norm(s)),
            min_m=-s / 2,
            size_m=s,
            symmetries_discrete=np.zeros((0, 4, 4)),
        )
    path = tmp_path / "models_info_src.json"
    write_models_info(path, infos)
    return path.read_bytes()


def ycbv_members(tmp_path: Path) -> dict[str, bytes]:
    """BOP's ycbv_models.zip layout: models/, models_eval/, models_fine/ at the top level."""
    info = _models_info_bytes(tmp_path)
    members: dict[str, bytes] = {}
    for folder in ("models", "models_eval", "models_fine"):
        members[f"{folder}/models_info.json"] = info
        for obj_id, size in BOX_SIZES_MM.items():
            # distinct contents per folder, so the test can tell which one was installed
            scale = {"models": 1.0, "models_eval": 1.5, "models_fine": 2.0}[folder]
            data = _box_ply(tuple(v * scale for v in size))
            members[f"{folder}/obj_{obj_id:06d}.ply"] = data
    return members


def zip_bytes(members: dict[str, bytes], *, compression: int = zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buf.getvalue()


def targz_bytes(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tf:
        for name, data in members.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    return buf.getvalue()


TRIANGLE_OBJ = b"v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nf 1 2 3\n"


def _urdf(name: str, meshes: list[str]) -> bytes:
    links = "".join(
        f'<link name="l{i}"><visual><geometry><mesh filename="{m}"/></geometry></visual>'
        f'<collision><geometry><mesh filename="{m}"/></geometry></collision></link>'
        for i, m in enumerate(meshes)
    )
    return f'<?xml version="1.0"?>\n<robot name="{name}">{links}</robot>\n'.encode()


def gripper_members(
    *, root: str = "burg-toolkit-dev/", drop: str | None = None, broken: str | None = None
) -> dict[str, bytes]:
    """The burg-toolkit repository layout, nine tiny grippers plus unused upstream assets."""
    assets = root + "burg_toolkit/gripper/assets/"
    members = {
        root + "LICENSE.md": b"MIT License\n\nCopyright (c) test\n",
        root + "burg_toolkit/__init__.py": b"",
        assets + "dummy_xyz_robot.urdf": _urdf("dummy", []),
        assets + "rg2/model.urdf": _urdf("rg2", ["meshes/a.obj"]),
        assets + "rg2/meshes/a.obj": TRIANGLE_OBJ,
    }
    for name in GRIPPER_NAMES:
        if name == drop:
            continue
        meshes = ["meshes/base.obj", f"meshes/{name}_finger.obj"]
        members[assets + f"{name}/model.urdf"] = _urdf(name, meshes)
        members[assets + f"{name}/meshes/base.obj"] = TRIANGLE_OBJ
        if name != broken:
            members[assets + f"{name}/meshes/{name}_finger.obj"] = (
                TRIANGLE_OBJ + f"# {name}\n".encode()
            )
    return members


def _no_staging_left(folder: Path) -> bool:
    return not folder.exists() or not any(
        p.name.startswith((".graspbench-fetch-", ".models.old", ".franka.old"))
        for p in folder.iterdir()
    )


# ---------------------------------------------------------------------------------------------
# ycbv-models
# ---------------------------------------------------------------------------------------------


def test_ycbv_models_installs_models_folder_only(server: Server, tmp_path: Path) -> None:
    members = ycbv_members(tmp_path)
    data = zip_bytes(members)
    url = server.serve("/bop/ycbv_models.zip", data)
    events: list[FetchProgress] = []
    out = tmp_path / "out"
    sha = hashlib.sha256(data).hexdigest()

    result = fetch("ycbv-models", out, url=url, sha256=sha.upper(), progress=events.append, **FAST)

    models = out / "ycbv" / "models"
    assert result.root == out / "ycbv"
    assert result.installed == (models,)
    assert result.sha256 == sha
    assert result.download is not None and result.download.size_bytes == len(data)
    assert not result.reused
    # exactly models/ (+ our marker), byte-identical; models_eval / models_fine not installed
    expected = {n.split("/", 1)[1]: b for n, b in members.items() if n.startswith("models/")}
    got = {p.name: p.read_bytes() for p in models.iterdir() if p.name != MARKER_NAME}
    assert got == expected
    assert sorted(p.name for p in (out / "ycbv").iterdir()) == ["models"]
    marker = json.loads((models / MARKER_NAME).read_text())
    assert marker["url"] == url and marker["sha256"] == sha and marker["target"] == "ycbv-models"
    # the archive and the downloads folder are gone, no staging folder left
    assert not (out / DOWNLOADS_DIRNAME).exists()
    assert _no_staging_left(out / "ycbv")
    # progress: download monotone up to the size, then verify, extract, install
    dl = [e for e in events if e.phase == "download"]
    assert [e.done_bytes for e in dl] == sorted(e.done_bytes for e in dl)
    assert dl[-1].done_bytes == dl[-1].total_bytes == len(data)
    phases = [e.phase for e in events]
    firsts = sorted({p: phases.index(p) for p in phases}.items(), key=lambda kv: kv[1])
    assert [p for p, _ in firsts] == ["download", "verify", "extract", "install"]
    # the project's own BOP reader takes it (with a split folder beside it)
    from graspbench_core.bop import BopDataset

    (out / "ycbv" / "test").mkdir()
    ds = BopDataset(out / "ycbv")
    assert ds.obj_ids() == [1, 2, 3]
    np.testing.assert_allclose(ds.mesh(2).extents, np.asarray(BOX_SIZES_MM[2]) / 1000.0)

    # a second call reuses the install without asking the server again
    n_requests = len(server.state.requests)
    again = fetch("ycbv-models", out, url=url, **FAST)
    assert again.reused and again.download is None and again.sha256 == sha
    assert len(server.state.requests) == n_requests


def test_ycbv_models_under_a_wrapping_folder(server: Server, tmp_path: Path) -> None:
    members = {f"ycbv/{k}": v for k, v in ycbv_members(tmp_path).items()}
    url = server.serve("/wrapped.zip", zip_bytes(members))
    fetch("ycbv-models", tmp_path / "out", url=url, **FAST)
    names = sorted(p.name for p in (tmp_path / "out" / "ycbv" / "models").iterdir())
    assert names == sorted(
        [MARKER_NAME, "models_info.json"] + [f"obj_{i:06d}.ply" for i in BOX_SIZES_MM]
    )


def test_ycbv_archive_without_models_folder(server: Server, tmp_path: Path) -> None:
    members = {k: v for k, v in ycbv_members(tmp_path).items() if not k.startswith("models/")}
    url = server.serve("/nomodels.zip", zip_bytes(members))
    out = tmp_path / "out"
    with pytest.raises(ArchiveError) as err:
        fetch("ycbv-models", out, url=url, **FAST)
    msg = str(err.value)
    assert url in msg and "models/models_info.json" in msg
    assert "models_eval/" in msg and "models_fine/" in msg  # says what the archive holds
    assert not (out / "ycbv" / "models").exists()
    assert _no_staging_left(out / "ycbv")
    assert not any((out / DOWNLOADS_DIRNAME).iterdir())  # the useless archive is deleted


def test_ycbv_models_info_lists_a_missing_model(server: Server, tmp_path: Path) -> None:
    members = ycbv_members(tmp_path)
    del members["models/obj_000002.ply"]
    url = server.serve("/missing.zip", zip_bytes(members))
    with pytest.raises(ArchiveError, match=r"objects \[2\]"):
        fetch("ycbv-models", tmp_path / "out", url=url, **FAST)
    assert not (tmp_path / "out" / "ycbv" / "models").exists()


# ---------------------------------------------------------------------------------------------
# grippers
# ---------------------------------------------------------------------------------------------


def test_grippers_tar_gz_into_registry_layout(server: Server, tmp_path: Path) -> None:
    members = gripper_members()
    url = server.serve(
        "/mrudorfer/burg-toolkit/archive/refs/heads/dev.tar.gz", targz_bytes(members)
    )
    out = tmp_path / "grippers"
    result = fetch("grippers", out, url=url, **FAST)

    assert result.root == out
    assert result.installed == tuple(out / n for n in GRIPPER_NAMES)
    assert set(GRIPPER_ASSET_FOLDERS) == set(GRIPPER_NAMES)
    assets = "burg-toolkit-dev/burg_toolkit/gripper/assets/"
    for name in GRIPPER_NAMES:
        urdf = out / name / "model.urdf"
        assert urdf.read_bytes() == members[assets + f"{name}/model.urdf"]
        meshes = check_urdf_meshes(urdf)  # every referenced mesh is there
        assert {p.name: p.read_bytes() for p in meshes} == {
            "base.obj": members[assets + f"{name}/meshes/base.obj"],
            f"{name}_finger.obj": members[assets + f"{name}/meshes/{name}_finger.obj"],
        }
    # unused upstream assets are skipped; the license comes along
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [*GRIPPER_NAMES, "LICENSE-burg-toolkit.md"]
    )
    assert (out / "LICENSE-burg-toolkit.md").read_bytes() == members["burg-toolkit-dev/LICENSE.md"]
    assert "GRASPBENCH_GRIPPERS=" + str(out) in result.usage
    assert "--grippers " + str(out) in result.usage


def test_gripper_install_is_all_or_nothing(
    server: Server, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A rename failing midway (the fifth gripper) leaves the nine old grippers, not a mix."""
    import graspbench_core.fetch as fetch_mod

    out = tmp_path / "g"
    old_url = server.serve("/old.zip", zip_bytes(gripper_members()))
    fetch("grippers", out, url=old_url, **FAST)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert len(before) >= 9 * 3 + 1

    new_members = {
        k: v + b"# new\n" if k.endswith(".obj") else v for k, v in gripper_members().items()
    }
    new_url = server.serve("/new.zip", zip_bytes(new_members))
    real_replace = os.replace
    fail_on = out / GRIPPER_NAMES[4]
    calls: list[Path] = []

    def flaky_replace(src, dst) -> None:
        if Path(dst) == fail_on and ".graspbench-fetch-" in str(src):
            calls.append(Path(dst))
            raise OSError(f"simulated failure moving {src} to {dst}")
        real_replace(src, dst)

    monkeypatch.setattr(fetch_mod.os, "replace", flaky_replace)
    with pytest.raises(OSError, match="simulated failure"):
        fetch("grippers", out, url=new_url, force=True, **FAST)
    monkeypatch.setattr(fetch_mod.os, "replace", real_replace)
    assert calls == [fail_on]  # it failed midway: four new grippers were already in place
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    downloads = {k for k in after if k.parts[0] == DOWNLOADS_DIRNAME}
    assert {k: v for k, v in after.items() if k not in downloads} == before  # all old ones
    assert not [
        p for p in out.iterdir() if p.name.startswith((".graspbench-old-", ".graspbench-fetch-"))
    ]

    fetch("grippers", out, url=new_url, force=True, **FAST)  # and then all new ones
    for name in GRIPPER_NAMES:
        assert (out / name / "meshes" / "base.obj").read_bytes().endswith(b"# new\n")


def test_grippers_archive_missing_a_gripper(server: Server, tmp_path: Path) -> None:
    url = server.serve("/dev.zip", zip_bytes(gripper_members(drop="sawyer")))
    out = tmp_path / "grippers"
    with pytest.raises(ArchiveError) as err:
        fetch("grippers", out, url=url, **FAST)
    msg = str(err.value)
    assert url in msg and "sawyer (upstream sawyer/model.urdf)" in msg and "rg2" in msg
    assert not out.exists() or sorted(p.name for p in out.iterdir()) == [DOWNLOADS_DIRNAME]


def test_grippers_archive_with_missing_mesh(server: Server, tmp_path: Path) -> None:
    url = server.serve("/dev.zip", zip_bytes(gripper_members(broken="wsg_32")))
    out = tmp_path / "grippers"
    with pytest.raises(ArchiveError, match=r"'wsg_32'.*wsg_32_finger\.obj"):
        fetch("grippers", out, url=url, **FAST)
    assert not any((out / n).exists() for n in GRIPPER_NAMES)  # nothing half-installed


def test_real_gripper_assets_load_through_the_registry(
    server: Server, tmp_path: Path, grippers_dir: Path
) -> None:
    """The nine real burg-toolkit folders, zipped here as GitHub would, load as ``real``."""
    members: dict[str, bytes] = {}
    for p in sorted(grippers_dir.rglob("*")):
        if p.is_file():
            rel = p.relative_to(grippers_dir).as_posix()
            prefix = "" if rel == "LICENSE.md" else "burg_toolkit/gripper/assets/"
            members[f"burg-toolkit-8ae6868b/{prefix}{rel}"] = p.read_bytes()
    url = server.serve("/real.zip", zip_bytes(members, compression=zipfile.ZIP_STORED))
    out = tmp_path / "grippers"
    fetch("grippers", out, url=url, **FAST)

    from graspbench_core.grippers import get_gripper

    spec = get_gripper("wsg_50", grippers_dir=out)
    assert spec.model_source == "real"
    assert Path(spec.urdf_path).resolve() == (out / "wsg_50" / "model.urdf").resolve()
    assert max(spec.width_m) > 0.09  # the real WSG 50 opens to ~0.11 m


# ---------------------------------------------------------------------------------------------
# Resume, restart, retries
# ---------------------------------------------------------------------------------------------


def test_interrupted_transfer_resumes_with_range(server: Server, tmp_path: Path) -> None:
    data = zip_bytes(ycbv_members(tmp_path), compression=zipfile.ZIP_STORED)
    url = server.serve("/ycbv_models.zip", data)
    cut = len(data) * 2 // 5
    server.state.interrupt_after, server.state.interrupt_requests = cut, 1
    out = tmp_path / "out"

    with pytest.raises(DownloadError) as err:
        fetch("ycbv-models", out, url=url, retries=0, **FAST)
    part = next((out / DOWNLOADS_DIRNAME).glob("*.part"))
    assert err.value.status is None
    assert url in str(err.value) and str(part) in str(err.value)
    assert f"{cut} of {len(data)} bytes" in str(err.value)
    assert part.read_bytes() == data[:cut]  # kept for resuming
    assert not (out / "ycbv" / "models").exists()

    events: list[FetchProgress] = []
    result = fetch(
        "ycbv-models", out, url=url, retries=0, keep_archive=True, progress=events.append, **FAST
    )
    second = server.state.requests[-1]
    assert second["range"] == f"bytes={cut}-"
    assert second["if_range"] is not None  # the first response's ETag
    assert second["status"] == 206
    assert result.download is not None
    assert result.download.resumed_from_bytes == cut and not result.download.restarted
    assert result.download.path.read_bytes() == data  # byte-identical
    assert result.sha256 == hashlib.sha256(data).hexdigest()
    assert not part.exists()
    assert events[0].phase == "download" and events[0].done_bytes == cut
    assert events[0].resumed_from_bytes == cut
    assert (out / "ycbv" / "models" / "models_info.json").is_file()


def test_server_ignoring_range_restarts(server: Server, tmp_path: Path) -> None:
    data = zip_bytes(gripper_members())
    url = server.serve("/dev.zip", data)
    server.state.support_range = False
    server.state.interrupt_after, server.state.interrupt_requests = len(data) // 3, 1
    dest = tmp_path / "dl" / "dev.zip"

    with pytest.raises(DownloadError):
        download(url, dest, retries=0, **FAST)
    assert dest.with_name("dev.zip.part").stat().st_size == len(data) // 3

    result = download(url, dest, retries=0, **FAST)
    last = server.state.requests[-1]
    assert last["range"] == f"bytes={len(data) // 3}-" and last["status"] == 200
    assert result.restarted and result.resumed_from_bytes == 0
    assert dest.read_bytes() == data
    assert not dest.with_name("dev.zip.part").exists()


def test_changed_file_is_not_spliced(server: Server, tmp_path: Path) -> None:
    """If-Range: a .part of an older version restarts instead of being appended to."""
    old = bytes(range(256)) * 40
    new = bytes(reversed(range(256))) * 50
    url = server.serve("/f.bin", old)
    server.state.interrupt_after, server.state.interrupt_requests = 3000, 1
    dest = tmp_path / "f.bin"
    with pytest.raises(DownloadError):
        download(url, dest, retries=0, **FAST)
    server.state.files["/f.bin"] = new
    result = download(url, dest, retries=0, **FAST)
    assert server.state.requests[-1]["status"] == 200  # the server saw a stale If-Range
    assert result.restarted and dest.read_bytes() == new


def test_retries_resume_inside_one_call(server: Server, tmp_path: Path) -> None:
    data = bytes(np.random.default_rng(0).integers(0, 256, 50_000, dtype=np.uint8))
    url = server.serve("/blob.bin", data)
    server.state.interrupt_after, server.state.interrupt_requests = 10_000, 2
    result = download(url, tmp_path / "blob.bin", retries=2, chunk_bytes=4096, **FAST)
    assert [r["range"] for r in server.state.requests] == [None, "bytes=10000-", "bytes=20000-"]
    assert result.resumed_from_bytes == 20_000
    assert (tmp_path / "blob.bin").read_bytes() == data


def test_complete_part_answered_416_is_used(server: Server, tmp_path: Path) -> None:
    data = b"x" * 1000
    url = server.serve("/whole.bin", data)
    dest = tmp_path / "whole.bin"
    dest.with_name("whole.bin.part").write_bytes(data)
    dest.with_name("whole.bin.part.json").write_text(json.dumps({"url": url}))
    result = download(url, dest, retries=0, **FAST)
    assert server.state.requests[-1]["status"] == 416
    assert result.resumed_from_bytes == 1000 and dest.read_bytes() == data


# ---------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------


def test_http_404(server: Server, tmp_path: Path) -> None:
    url = server.url("/does/not/exist.zip")
    out = tmp_path / "out"
    with pytest.raises(DownloadError) as err:
        fetch("grippers", out, url=url, **FAST)
    assert err.value.status == 404 and err.value.url == url
    assert "HTTP 404" in str(err.value) and url in str(err.value)
    assert len(server.state.requests) == 1  # HTTP errors are not retried
    assert not any(out.rglob("*.part")) and not any((out / n).exists() for n in GRIPPER_NAMES)


def test_connection_refused_is_a_download_error(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    url = f"http://127.0.0.1:{port}/x.zip"
    with pytest.raises(DownloadError, match=r"download of http://127\.0\.0\.1:\d+/x\.zip failed"):
        download(url, tmp_path / "x.zip", retries=1, **FAST)


def test_checksum_mismatch_deletes_the_download(server: Server, tmp_path: Path) -> None:
    data = zip_bytes(ycbv_members(tmp_path))
    url = server.serve("/ycbv_models.zip", data)
    out = tmp_path / "out"
    wrong = "0" * 64
    with pytest.raises(ChecksumError) as err:
        fetch("ycbv-models", out, url=url, sha256=wrong, **FAST)
    msg = str(err.value)
    assert url in msg and wrong in msg and hashlib.sha256(data).hexdigest() in msg
    assert not any((out / DOWNLOADS_DIRNAME).iterdir())
    assert not (out / "ycbv" / "models").exists()
    with pytest.raises(ValueError, match="64 hexadecimal"):
        fetch("ycbv-models", out, url=url, sha256="abc", **FAST)


def test_corrupt_archive(server: Server, tmp_path: Path) -> None:
    members = ycbv_members(tmp_path)
    data = bytearray(zip_bytes(members, compression=zipfile.ZIP_STORED))
    victim = members["models/obj_000003.ply"]
    at = bytes(data).index(victim) + len(victim) // 2
    data[at] ^= 0xFF  # one flipped byte inside a member: CRC mismatch
    url = server.serve("/corrupt.zip", bytes(data))
    out = tmp_path / "out"
    with pytest.raises(ArchiveError) as err:
        fetch("ycbv-models", out, url=url, **FAST)
    assert "models/obj_000003.ply" in str(err.value) and "corrupt" in str(err.value)
    assert url in str(err.value)
    assert not (out / "ycbv" / "models").exists()
    assert _no_staging_left(out / "ycbv")
    assert not any((out / DOWNLOADS_DIRNAME).iterdir())  # deleted: no point resuming it


@pytest.mark.parametrize(
    "payload",
    [b"<html>Rate limit exceeded</html>", b"PK\x03\x04 truncated zip", b"\x1f\x8b\x08 broken"],
)
def test_not_an_archive(server: Server, tmp_path: Path, payload: bytes) -> None:
    url = server.serve("/bad.tar.gz", payload)
    with pytest.raises(ArchiveError, match="not a readable zip or tar archive"):
        fetch("grippers", tmp_path / "out", url=url, **FAST)


def test_truncated_tar_gz(server: Server, tmp_path: Path) -> None:
    data = targz_bytes(gripper_members())
    url = server.serve("/dev.tar.gz", data[: len(data) // 2])
    with pytest.raises(ArchiveError) as err:
        fetch("grippers", tmp_path / "out", url=url, **FAST)
    assert url in str(err.value)
    assert not any((tmp_path / "out" / n).exists() for n in GRIPPER_NAMES)


def test_unsafe_member_path(server: Server, tmp_path: Path) -> None:
    members = ycbv_members(tmp_path)
    members["models/../../evil.txt"] = b"x"
    url = server.serve("/evil.zip", zip_bytes(members))
    with pytest.raises(ArchiveError, match="unsafe member path"):
        fetch("ycbv-models", tmp_path / "out", url=url, **FAST)
    assert not list(tmp_path.rglob("evil.txt"))


def test_foreign_folder_needs_force_and_failures_keep_the_old_install(
    server: Server, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    mine = out / "ycbv" / "models"
    mine.mkdir(parents=True)
    (mine / "my_notes.txt").write_text("user data")
    good = server.serve("/good.zip", zip_bytes(ycbv_members(tmp_path)))
    with pytest.raises(ValueError, match=r"already exist.*--force"):
        fetch("ycbv-models", out, url=good, **FAST)
    assert server.state.requests == []  # refused before downloading anything
    assert (mine / "my_notes.txt").read_text() == "user data"

    fetch("ycbv-models", out, url=good, force=True, **FAST)
    assert not (mine / "my_notes.txt").exists() and (mine / "models_info.json").is_file()
    before = {p.name: p.read_bytes() for p in mine.iterdir()}

    bad = server.serve("/bad.zip", b"PK\x03\x04 not really")
    with pytest.raises(ArchiveError):
        fetch("ycbv-models", out, url=bad, force=True, **FAST)
    assert {p.name: p.read_bytes() for p in mine.iterdir()} == before  # untouched
    assert _no_staging_left(out / "ycbv")


# ---------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------


def _data_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="graspbench data")
    sub = parser.add_subparsers(dest="data_command")
    register_fetch(sub)
    return parser


def test_cli_grippers(server: Server, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    url = server.serve("/dev.zip", zip_bytes(gripper_members()))
    out = tmp_path / "g"
    args = _data_parser().parse_args(
        ["fetch", "grippers", "--out", str(out), "--url", url, "--timeout", "5"]
    )
    assert args.func(args) == 0
    printed = capsys.readouterr()
    assert f"data is in {out}" in printed.out
    assert f"GRASPBENCH_GRIPPERS={out}" in printed.out and f"--grippers {out}" in printed.out
    assert "not checked: pass --sha256" in printed.out
    assert "download" in printed.err  # the progress bar
    assert all((out / n / "model.urdf").is_file() for n in GRIPPER_NAMES)

    assert args.func(args) == 0  # second time: already present
    assert "already present" in capsys.readouterr().out


def test_cli_ycbv_and_errors(server: Server, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    data = zip_bytes(ycbv_members(tmp_path))
    url = server.serve("/ycbv_models.zip", data)
    out = tmp_path / "d"
    parser = _data_parser()
    sha = hashlib.sha256(data).hexdigest()
    args = parser.parse_args(
        ["fetch", "ycbv-models", "--out", str(out), "--url", url, "--sha256", sha, "--no-progress"]
    )
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert f"--dataset {out / 'ycbv'}" in printed and f"sha256 {sha}" in printed
    assert f"installed: {out / 'ycbv' / 'models'}" in printed

    missing = server.url("/nope.zip")
    args = parser.parse_args(
        ["fetch", "ycbv-models", "--out", str(tmp_path / "e"), "--url", missing, "--no-progress"]
    )
    assert args.func(args) == 1
    err = capsys.readouterr().err
    assert err.startswith("graspbench data fetch: error:") and "HTTP 404" in err and missing in err

    with pytest.raises(SystemExit):
        parser.parse_args(["fetch", "ycbv", "--out", str(out)])  # unknown target


def test_cli_coexists_with_the_data_group(server: Server, tmp_path: Path) -> None:
    """Registered on the real ``graspbench data`` subparsers beside ``make-demo``."""
    from graspbench_core.cli import build_parser

    parser = build_parser()
    data_parser = parser._subparsers._group_actions[0].choices["data"]  # type: ignore[union-attr]
    data_sub = data_parser._subparsers._group_actions[0]  # type: ignore[union-attr]
    assert {"make-demo", "fetch"} <= set(data_sub.choices)
    url = server.serve("/dev.zip", zip_bytes(gripper_members()))
    args = parser.parse_args(
        ["data", "fetch", "grippers", "--out", str(tmp_path / "g"), "--url", url, "--no-progress"]
    )
    assert args.func(args) == 0
    assert (tmp_path / "g" / "franka" / "model.urdf").is_file()

"""``graspbench data fetch published-assets``: the paper's release downloaded from a loopback
server that answers as the Hugging Face Hub does (a paged tree listing with each file's digest,
files under ``resolve/``), with real YCB-V meshes in metres and real estimates under the
release's names; the downloaded tree is what ``[published_assets]`` reads."""

from __future__ import annotations

import hashlib
import json

import pytest

from graspbench_core.cli import main
from graspbench_core.config import load_config
from graspbench_core.fetch import ChecksumError, DownloadError
from graspbench_core.fetch_published_assets import fetch_published_assets, list_release
from graspbench_core.meshes import load_object_mesh

from .conftest import POSE_RESULTS, YCBV, experiment_toml
from .test_fetch import FAST, Server

REPO = "varunburde/perceptpick"
TREE = f"/api/datasets/{REPO}/tree/main/ycbv?recursive=true"


@pytest.fixture()
def server():
    s = Server()
    try:
        yield s
    finally:
        s.close()


def _release_files() -> dict[str, bytes]:
    """A small release: GT and Poisson meshes of object 6 in metres (OBJ), a VHACD stand-in,
    and the estimators' CSVs (real GDRNPP / ZS6D rows)."""
    files: dict[str, bytes] = {}
    for method, src in (("GT", YCBV / "models"), ("Poisson", YCBV / "recon" / "berkeley_poisson")):
        mesh = load_object_mesh(src / "obj_000006.ply")  # metres
        files[f"ycbv/{method}/meshes/obj_000006.obj"] = mesh.export(file_type="obj").encode()
        files[f"ycbv/{method}/vhacd/obj_000006_vhacd.obj"] = b"# not fetched by default\n"
    files["ycbv/GT/pose_estimates/FoundationPose.csv"] = (
        POSE_RESULTS / "gdrnppso_ycbv-test.csv"
    ).read_bytes()
    files["ycbv/Poisson/pose_estimates/MegaPose.csv"] = (
        POSE_RESULTS / "zs6d_ycbv-test.csv"
    ).read_bytes()
    return files


def _entry(path: str, body: bytes, *, lfs: bool) -> dict:
    git = hashlib.sha1(f"blob {len(body)}\0".encode() + body).hexdigest()
    e = {"type": "file", "path": path, "size": len(body), "oid": git}
    if lfs:
        e["lfs"] = {"oid": hashlib.sha256(body).hexdigest(), "size": len(body)}
    return e


def _serve_release(server: Server, files: dict[str, bytes], *, page: int = 3) -> None:
    """The tree listing in pages of ``page`` entries (``Link: rel="next"``), meshes in LFS."""
    entries = [{"type": "directory", "path": "ycbv/GT", "size": 0, "oid": "0" * 40}]
    entries += [_entry(p, b, lfs=p.endswith(".obj")) for p, b in files.items()]
    pages = [entries[i : i + page] for i in range(0, len(entries), page)]
    for k, chunk in enumerate(pages):
        path = TREE if k == 0 else f"{TREE}&cursor={k}"
        server.serve(path, json.dumps(chunk).encode())
        if k + 1 < len(pages):
            server.state.headers[path] = {"Link": f'<{TREE}&cursor={k + 1}>; rel="next"'}
    for p, b in files.items():
        server.serve(f"/datasets/{REPO}/resolve/main/{p}", b)


def test_the_release_is_listed_over_pages_downloaded_verified_and_read(server, tmp_path) -> None:
    files = _release_files()
    _serve_release(server, files)
    base = server.url("")
    assert {f.path for f in list_release(base_url=base)} == set(files)  # every page
    got = fetch_published_assets(tmp_path / "assets", base_url=base, **FAST)
    wanted = {p.removeprefix("ycbv/") for p in files if "/vhacd/" not in p}
    assert set(got.downloaded) == wanted and not got.reused
    for p in wanted:
        assert (got.root / p).read_bytes() == files[f"ycbv/{p}"]
    assert not (got.root / "GT/vhacd").exists()  # not a default part
    # a second call downloads nothing
    n_requests = len(server.state.requests)
    again = fetch_published_assets(tmp_path / "assets", base_url=base, **FAST)
    assert set(again.reused) == wanted and not again.downloaded
    resolves = [r for r in server.state.requests[n_requests:] if "/resolve/" in r["path"]]
    assert not resolves
    # what it wrote is what an experiment reads
    cfg = load_config(
        experiment_toml(
            tmp_path / "exp.toml",
            store=tmp_path / "store",
            objects=(6,),
            results=None,
            conditions=("gt->gt", "recon->recon"),
            extra=f'[published_assets]\nroot = "{got.root}"\n',
        )
    )
    assert [e.name for e in cfg.estimators] == ["FoundationPose", "MegaPose-Poisson"]


def test_an_interrupted_file_resumes_and_a_bad_digest_is_refused(server, tmp_path) -> None:
    files = _release_files()
    _serve_release(server, files)
    base = server.url("")
    # the three listing pages (shorter than that) and then the first file, cut after 1000 bytes
    server.state.interrupt_after, server.state.interrupt_requests = 1000, 4
    with pytest.raises(DownloadError):
        fetch_published_assets(tmp_path / "assets", base_url=base, retries=0, **FAST)
    got = fetch_published_assets(tmp_path / "assets", base_url=base, **FAST)
    ranged = [r for r in server.state.requests if r["range"]]
    assert ranged and ranged[0]["status"] == 206  # the interrupted file resumed
    assert len(got.downloaded) == 4
    # a file whose bytes differ from the listed digest: deleted, named
    mesh = f"/datasets/{REPO}/resolve/main/ycbv/Poisson/meshes/obj_000006.obj"
    server.state.files[mesh] = files["ycbv/Poisson/meshes/obj_000006.obj"].replace(b"v ", b"v  ", 1)
    with pytest.raises(ChecksumError, match="SHA-256 mismatch"):
        fetch_published_assets(tmp_path / "other", base_url=base, methods=["Poisson"], **FAST)
    assert not (tmp_path / "other/ycbv/Poisson/meshes/obj_000006.obj").exists()


def test_the_cli_fetches_and_says_where_it_is(server, tmp_path, capsys) -> None:
    _serve_release(server, _release_files())
    argv = ["data", "fetch", "published-assets", "--out", str(tmp_path / "a")]
    assert main([*argv, "--url", server.url(""), "--no-progress", "--methods", "GT"]) == 0
    out = capsys.readouterr().out
    assert "2 file(s) downloaded" in out  # GT: its mesh and its CSV
    assert f'[published_assets] root = "{tmp_path / "a" / "ycbv"}"' in out
    assert main([*argv, "--url", server.url("/nothing"), "--no-progress"]) == 1
    assert "HTTP 404" in capsys.readouterr().err

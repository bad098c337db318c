"""Grasp candidates of one (object mesh, gripper): the :class:`GraspSet` value and its file.

A grasp is a gripper TCP pose ``T_o2g`` in the **object frame** (metres), in the gripper frame
convention of :mod:`graspbench_core.grippers`: TCP at the origin, ``+z`` the approach direction,
``+x`` the closing axis, ``+y = z × x``. ``contacts_m[i, 0]`` lies on the ``-x`` side of the TCP
and ``contacts_m[i, 1]`` on the ``+x`` side, so
``contacts_m[i, 1] - contacts_m[i, 0] == width_m[i] * T_o2g[i, :3, 0]``.

This module owns the ``.npz`` format (write, read, check). Keys:

========================  ===============  ==================================================
key                       dtype / shape    meaning
========================  ===============  ==================================================
``format``                str              ``"graspbench.GraspSet"``
``format_version``        int64 ()         ``2`` (version 1 files are read too, see below)
``T_o2g``                 float64 (N,4,4)  TCP poses in the object frame, metres
``width_m``               float64 (N,)     jaw width at the two contacts, metres
``contacts_m``            float64 (N,2,3)  contact points in the object frame, metres
``gripper``               str              gripper registry name
``gripper_model_source``  str              ``real`` / ``packaged`` / ``approximate`` (v2)
``gripper_urdf_hash``     str              ``GripperSpec.urdf_hash`` of the model (v2)
``mesh_hash``             str              :func:`graspbench_core.meshes.mesh_content_hash`
``mesh_source``           str              where the mesh came from (path), may be empty
``seed``                  int64 ()         the seed, or ``-1`` when none was given
``params_json``           str              JSON object: the sampling parameters used
``counts_json``           str              JSON object: kept / rejected counts by reason
``content_sha256``        str              SHA-256 of the grasp data (see below); optional
========================  ===============  ==================================================

``content_sha256`` is the hex SHA-256 of the keys in :data:`CHECKSUM_KEYS`, each as its name,
dtype, shape and bytes in that order; written since graspbench checks its caches, verified
when present (files written before lack it and are checked for finite values only). A file that
fails any check raises :class:`CorruptGraspSetError` (or another ``ValueError`` naming the file
and key); :func:`read_cached_candidates` moves such a cached file aside.

Version 1 files (written before the gripper model was recorded) lack the two ``gripper_*``
model keys: they are read with both as ``""`` (unknown), and a caller that needs the model (the
runner reusing a cached candidate set) refuses them with a message that says so.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .atomic import atomic_write_bytes

__all__ = [
    "CHECKSUM_KEYS",
    "GRASPSET_FORMAT",
    "GRASPSET_FORMAT_VERSION",
    "CorruptGraspSetError",
    "GraspSet",
    "load_grasps",
    "read_cached_candidates",
    "reuse_problem",
    "save_grasps",
    "store_candidates_path",
]

log = logging.getLogger(__name__)

GRASPSET_FORMAT = "graspbench.GraspSet"
"""Value of the ``format`` key of a grasp-set ``.npz`` file."""
GRASPSET_FORMAT_VERSION = 2
"""Current value of the ``format_version`` key (written; versions 1 and 2 are read)."""
_READABLE_VERSIONS = (1, 2)
MODEL_SOURCES: tuple[str, ...] = ("real", "packaged", "approximate")
"""Values of ``GraspSet.gripper_model_source`` (besides ``""``, unknown)."""
_V2_KEYS = ("gripper_model_source", "gripper_urdf_hash")

CHECKSUM_KEYS = (
    "T_o2g",
    "width_m",
    "contacts_m",
    "gripper",
    "mesh_hash",
    "seed",
    "params_json",
    "counts_json",
)
"""The keys ``content_sha256`` covers (the grasps and what they were sampled for)."""
_CHECKSUM_KEY = "content_sha256"
CORRUPT_SUFFIX = ".corrupt"
"""Appended to a cached candidate file that failed its checks when it is moved aside."""


class CorruptGraspSetError(ValueError):
    """A grasp-set file that cannot be read back as written (damaged bytes, checksum)."""


def content_checksum(arrays: Mapping[str, np.ndarray]) -> str:
    """Hex SHA-256 of :data:`CHECKSUM_KEYS` of an ``.npz``'s arrays (name, dtype, shape, bytes)."""
    h = hashlib.sha256()
    for key in CHECKSUM_KEYS:
        a = np.ascontiguousarray(arrays[key])
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


_REQUIRED_KEYS = (
    "format",
    "format_version",
    "T_o2g",
    "width_m",
    "contacts_m",
    "gripper",
    "mesh_hash",
    "mesh_source",
    "seed",
    "params_json",
    "counts_json",
)


def _frozen_array(a: ArrayLike, shape_tail: tuple[int, ...], name: str) -> NDArray[np.float64]:
    arr = np.array(a, dtype=np.float64, copy=True)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        expected = "(N, " + ", ".join(str(s) for s in shape_tail) + ")" if shape_tail else "(N,)"
        raise ValueError(f"GraspSet.{name}: expected shape {expected}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"GraspSet.{name}: contains NaN or inf")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class GraspSet:
    """Grasp candidates of one gripper on one object mesh, in the object frame (metres).

    Arrays are float64 copies made read-only on construction.
    """

    T_o2g: NDArray[np.float64]
    """(N, 4, 4) TCP poses in the object frame: ``+z`` approach, ``+x`` closing axis."""
    width_m: NDArray[np.float64]
    """(N,) distance between the two contacts along ``+x`` (metres)."""
    contacts_m: NDArray[np.float64]
    """(N, 2, 3) contact points in the object frame: ``[:, 0]`` on the ``-x`` side (for
    three-finger grippers the thumb side), ``[:, 1]`` on the ``+x`` side."""
    gripper: str
    """Gripper registry name (``graspbench_core.grippers.GRIPPER_NAMES``)."""
    mesh_hash: str
    """Content hash of the mesh the grasps were sampled on (``mesh_content_hash``)."""
    seed: int | None = None
    """Seed the sampler was given (``None`` when it was given a Generator or nothing)."""
    params: dict[str, Any] = field(default_factory=dict)
    """Sampling parameters used (JSON-serialisable scalars)."""
    counts: dict[str, int] = field(default_factory=dict)
    """Candidates kept and rejected, by reason (see :mod:`graspbench_core.sampling`)."""
    mesh_source: str = ""
    """Where the mesh came from (a path), for provenance; may be empty."""
    gripper_model_source: str = ""
    """The gripper model the grasps were sampled for: ``real``, ``packaged`` or ``approximate``
    (``GripperSpec.model_source``); ``""`` unknown (a version 1 file, or not given)."""
    gripper_urdf_hash: str = ""
    """``GripperSpec.urdf_hash`` of that model (which URDF exactly); ``""`` unknown."""

    def __post_init__(self) -> None:
        T = _frozen_array(self.T_o2g, (4, 4), "T_o2g")
        w = _frozen_array(self.width_m, (), "width_m")
        c = _frozen_array(self.contacts_m, (2, 3), "contacts_m")
        if not (len(T) == len(w) == len(c)):
            raise ValueError(
                f"GraspSet: T_o2g, width_m and contacts_m must have the same length, got "
                f"{len(T)}, {len(w)}, {len(c)}"
            )
        if not isinstance(self.gripper, str) or not self.gripper:
            raise ValueError(f"GraspSet.gripper: expected a gripper name, got {self.gripper!r}")
        if self.gripper_model_source not in ("", *MODEL_SOURCES):
            raise ValueError(
                f"GraspSet.gripper_model_source: expected one of {', '.join(MODEL_SOURCES)} (or "
                f"'' for unknown), got {self.gripper_model_source!r}"
            )
        if not isinstance(self.gripper_urdf_hash, str):
            raise ValueError(
                f"GraspSet.gripper_urdf_hash: expected a string, got {self.gripper_urdf_hash!r}"
            )
        object.__setattr__(self, "T_o2g", T)
        object.__setattr__(self, "width_m", w)
        object.__setattr__(self, "contacts_m", c)
        object.__setattr__(self, "params", dict(self.params))
        object.__setattr__(self, "counts", {str(k): int(v) for k, v in self.counts.items()})
        if self.seed is not None:
            object.__setattr__(self, "seed", int(self.seed))

    def __len__(self) -> int:
        return len(self.width_m)

    @property
    def tcp_m(self) -> NDArray[np.float64]:
        """(N, 3) TCP positions in the object frame."""
        return self.T_o2g[:, :3, 3]

    @property
    def approach(self) -> NDArray[np.float64]:
        """(N, 3) unit approach directions (``+z`` of the gripper) in the object frame."""
        return self.T_o2g[:, :3, 2]

    @property
    def closing_axis(self) -> NDArray[np.float64]:
        """(N, 3) unit closing axes (``+x`` of the gripper) in the object frame."""
        return self.T_o2g[:, :3, 0]

    def select(self, index: ArrayLike) -> GraspSet:
        """A new set with the grasps at ``index`` (int indices or a boolean mask of length N).

        Metadata (gripper and its model, mesh hash, seed, params, counts) is kept unchanged.
        """
        idx = np.asarray(index)
        if idx.dtype == bool and idx.shape != (len(self),):
            raise ValueError(f"GraspSet.select: boolean mask must have shape ({len(self)},)")
        return GraspSet(
            T_o2g=self.T_o2g[idx],
            width_m=self.width_m[idx],
            contacts_m=self.contacts_m[idx],
            gripper=self.gripper,
            mesh_hash=self.mesh_hash,
            seed=self.seed,
            params=self.params,
            counts=self.counts,
            mesh_source=self.mesh_source,
            gripper_model_source=self.gripper_model_source,
            gripper_urdf_hash=self.gripper_urdf_hash,
        )

    def save(self, path: str | Path) -> Path:
        """Write this set to ``path`` (``.npz``); see :func:`save_grasps`."""
        return save_grasps(self, path)

    @classmethod
    def load(cls, path: str | Path) -> GraspSet:
        """Read a set written by :meth:`save`; see :func:`load_grasps`."""
        return load_grasps(path)


def save_grasps(grasps: GraspSet, path: str | Path) -> Path:
    """Write ``grasps`` to ``path`` as an uncompressed ``.npz`` (the format in the module doc).

    ``.npz`` is appended when ``path`` lacks it; the path actually written is returned. The write
    is atomic: a reader (or a resumed run) never sees a half-written file.
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    arrays = dict(
        format=np.array(GRASPSET_FORMAT),
        format_version=np.array(GRASPSET_FORMAT_VERSION, dtype=np.int64),
        T_o2g=grasps.T_o2g,
        width_m=grasps.width_m,
        contacts_m=grasps.contacts_m,
        gripper=np.array(grasps.gripper),
        gripper_model_source=np.array(grasps.gripper_model_source),
        gripper_urdf_hash=np.array(grasps.gripper_urdf_hash),
        mesh_hash=np.array(grasps.mesh_hash),
        mesh_source=np.array(grasps.mesh_source),
        seed=np.array(-1 if grasps.seed is None else grasps.seed, dtype=np.int64),
        params_json=np.array(json.dumps(grasps.params, sort_keys=True)),
        counts_json=np.array(json.dumps(grasps.counts, sort_keys=True)),
    )
    arrays[_CHECKSUM_KEY] = np.array(content_checksum(arrays))
    buf = io.BytesIO()
    # the keys are array names: none is numpy's allow_pickle keyword, which the stub types
    # alongside **kwds (passing it would store an array "allow_pickle" on NumPy < 2.1)
    np.savez(buf, **arrays)  # pyright: ignore[reportArgumentType]
    atomic_write_bytes(path, buf.getvalue())
    return path


def _str_key(data: Mapping[str, np.ndarray], key: str, path: Path) -> str:
    v = data[key]
    if v.shape != () or v.dtype.kind != "U":
        raise ValueError(
            f"{path}: key {key!r} must be a string, got dtype {v.dtype} shape {v.shape}"
        )
    return str(v)


def _json_key(data: Mapping[str, np.ndarray], key: str, path: Path) -> dict:
    text = _str_key(data, key, path)
    try:
        out = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: key {key!r} is not valid JSON: {exc}") from exc
    if not isinstance(out, dict):
        raise ValueError(f"{path}: key {key!r} must hold a JSON object, got {type(out).__name__}")
    return out


def load_grasps(path: str | Path) -> GraspSet:
    """Read a grasp-set ``.npz`` written by :func:`save_grasps`, checking its format.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    ValueError
        The file is not an ``.npz``, is not a graspbench grasp set, lacks a key, or a key has the
        wrong dtype / shape; the message names the file and the key and says what was expected.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: grasp set file not found")
    try:
        npz = np.load(path, allow_pickle=False)
    except Exception as exc:  # any damage: BadZipFile, EOFError, OSError, struct errors ...
        raise CorruptGraspSetError(
            f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})"
        ) from exc
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: expected an .npz archive (a graspbench GraspSet), got one array")
    with npz:
        try:
            data = {k: npz[k] for k in npz.files}
        except ValueError as exc:  # object arrays need pickle: not ours
            if "allow_pickle" not in str(exc):
                raise CorruptGraspSetError(f"{path}: a member is damaged ({exc})") from exc
            raise ValueError(f"{path}: contains a key graspbench cannot read: {exc}") from exc
        except Exception as exc:  # CRC mismatch, truncated member, bad .npy header ...
            raise CorruptGraspSetError(
                f"{path}: a member is damaged ({type(exc).__name__}: {exc})"
            ) from exc
    try:
        return _grasps_from_arrays(data, path)
    except (TypeError, OverflowError, UnicodeError) as exc:  # damaged metadata values
        raise CorruptGraspSetError(f"{path}: unreadable grasp set ({exc})") from exc


def _grasps_from_arrays(data: Mapping[str, np.ndarray], path: Path) -> GraspSet:
    missing = [k for k in _REQUIRED_KEYS if k not in data]
    if "format" in data and _str_key(data, "format", path) != GRASPSET_FORMAT:
        raise ValueError(
            f"{path}: key 'format' is {str(data['format'])!r}, expected {GRASPSET_FORMAT!r}"
        )
    if missing:
        raise ValueError(
            f"{path}: not a valid graspbench GraspSet file: missing key(s) {', '.join(missing)} "
            f"(expected keys: {', '.join(_REQUIRED_KEYS)})"
        )
    version = data["format_version"]
    if version.shape != () or version.dtype.kind not in "iu":
        raise ValueError(f"{path}: key 'format_version' must be an integer scalar")
    if int(version) not in _READABLE_VERSIONS:
        raise ValueError(
            f"{path}: key 'format_version' is {int(version)}, this graspbench reads versions "
            f"{', '.join(str(v) for v in _READABLE_VERSIONS)}"
        )
    if int(version) >= 2:
        missing = [k for k in _V2_KEYS if k not in data]
        if missing:
            raise ValueError(
                f"{path}: format_version {int(version)} file lacks key(s) {', '.join(missing)}"
            )
    model = {k: _str_key(data, k, path) if k in data else "" for k in _V2_KEYS}
    if model["gripper_model_source"] not in ("", *MODEL_SOURCES):
        raise ValueError(
            f"{path}: key 'gripper_model_source' is {model['gripper_model_source']!r}, expected "
            f"one of {', '.join(MODEL_SOURCES)}"
        )
    shapes = {"T_o2g": (4, 4), "width_m": (), "contacts_m": (2, 3)}
    arrays: dict[str, np.ndarray] = {}
    for key, tail in shapes.items():
        a = data[key]
        if a.dtype.kind != "f" or a.ndim != 1 + len(tail) or a.shape[1:] != tail:
            expected = "(N, " + ", ".join(str(s) for s in tail) + ")" if tail else "(N,)"
            raise ValueError(
                f"{path}: key {key!r} must be a float array of shape {expected}, got dtype "
                f"{a.dtype} shape {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{path}: key {key!r} contains NaN or inf")
        arrays[key] = a
    n = {k: len(v) for k, v in arrays.items()}
    if len(set(n.values())) != 1:
        raise ValueError(f"{path}: arrays have different lengths {n}")
    seed = data["seed"]
    if seed.shape != () or seed.dtype.kind not in "iu":
        raise ValueError(f"{path}: key 'seed' must be an integer scalar, got {seed.dtype}")
    seed_v = int(seed)
    if _CHECKSUM_KEY in data:
        recorded = _str_key(data, _CHECKSUM_KEY, path)
        actual = content_checksum(data)
        if recorded != actual:
            raise CorruptGraspSetError(
                f"{path}: content checksum mismatch (recorded {recorded[:12]}..., the data hash "
                f"to {actual[:12]}...): the file was changed or damaged after it was written"
            )
    return GraspSet(
        T_o2g=arrays["T_o2g"],
        width_m=arrays["width_m"],
        contacts_m=arrays["contacts_m"],
        gripper=_str_key(data, "gripper", path),
        mesh_hash=_str_key(data, "mesh_hash", path),
        mesh_source=_str_key(data, "mesh_source", path),
        seed=None if seed_v < 0 else seed_v,
        params=_json_key(data, "params_json", path),
        counts={k: int(v) for k, v in _json_key(data, "counts_json", path).items()},
        **model,
    )


def read_cached_candidates(path: str | Path) -> GraspSet | None:
    """A cached candidate set, or None when there is none or it fails its checks.

    A file that cannot be read back exactly as written (damaged, checksum mismatch, NaN, wrong
    format) is logged by name and moved aside to ``<name>.corrupt`` (keeping the evidence), so
    the caller samples it again; it is never fatal to anything else.
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        return load_grasps(path)
    except ValueError as exc:
        aside = path.with_name(path.name + CORRUPT_SUFFIX)
        with contextlib.suppress(FileNotFoundError):  # another process moved it first
            os.replace(path, aside)
        log.warning(
            "cached candidate set is unusable: %s; moved to %s, sampling it again", exc, aside
        )
        return None


def store_candidates_path(store_root: Path, mesh_source: str, gripper: str, obj_id: int) -> Path:
    """Where a results store caches the candidate set of one (mesh source, gripper, object)."""
    return Path(store_root) / "grasps" / mesh_source / gripper / f"obj_{obj_id:06d}.npz"


def reuse_problem(grasps: GraspSet, spec: Any, *, collision_free: bool | None = None) -> str:
    """Why a cached candidate set must not be reused for gripper ``spec`` ('' when it may).

    It may only for the gripper model it was sampled for (name, model source, URDF hash) and,
    when ``collision_free`` is given, with the same collision filter (sets written before the
    option were filtered).
    """
    have = (grasps.gripper, grasps.gripper_model_source, grasps.gripper_urdf_hash)
    want = (spec.name, spec.model_source, spec.urdf_hash)
    if have != want:
        return (
            f"was sampled for gripper model {have[0]} ({have[1] or 'unknown model'}, URDF hash "
            f"{have[2] or 'unknown'}), this run uses {want[0]} ({want[1]}, URDF hash "
            f"{want[2]}, {spec.urdf_path})"
        )
    if collision_free is not None:
        filtered = bool(grasps.params.get("collision_free", True))
        if filtered != collision_free:
            got = "collision-free" if filtered else "unfiltered"
            asked = "collision-free" if collision_free else "unfiltered (the paper's)"
            return f"is {got}, this run asks for {asked} candidates"
    return ""

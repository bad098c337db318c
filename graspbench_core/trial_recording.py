"""A trial's recording, and its file format: :class:`TrialFrame` and :class:`TrialRecording`.

A recording holds the states of one trial sampled at ``TrialSettings.record_rate_hz`` (world
frame, metres, radians, seconds); the inspector replays it and ``graspbench trial --record`` saves
it as JSON (``format = "graspbench.TrialRecording"``, ``format_version = 1``: poses as row-major
4x4 lists, joint positions driver first, then followers).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .atomic import atomic_write_text

__all__ = ["TrialFrame", "TrialRecording"]


@dataclass(frozen=True)
class TrialFrame:
    """One recorded state of a trial (world frame, metres): what a recording holds and what a
    viewer is streamed while the trial runs (``run_trial(on_frame=...)``)."""

    t_s: float
    """Simulated time since the trial started."""
    phase: str
    """The phase the trial was in."""
    T_w2g: NDArray[np.float64]
    """(4, 4) gripper TCP pose."""
    joint_q: NDArray[np.float64]
    """(1 + n_followers,) driver then follower joint positions."""
    T_w2o: NDArray[np.float64]
    """(4, 4) pose of the physical object."""
    contacts: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    """Gripper-object contacts now: ``(what touches, point on the gripper in the world, m)``
    per touching link (``finger 1 (name)``, ``palm (name)``; as in reasons)."""


@dataclass(frozen=True)
class TrialRecording:
    """States sampled at ``TrialSettings.record_rate_hz`` for replay (world frame, metres)."""

    t_s: NDArray[np.float64]
    """(K,) simulated time of each sample."""
    phase: tuple[str, ...]
    """(K,) phase of each sample."""
    T_w2g: NDArray[np.float64]
    """(K, 4, 4) gripper TCP poses."""
    joint_q: NDArray[np.float64]
    """(K, 1 + n_followers) driver then follower joint positions."""
    T_w2o: NDArray[np.float64]
    """(K, 4, 4) poses of the physical object."""
    joint_names: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.t_s)

    def frames(self) -> list[TrialFrame]:
        """The samples as :class:`TrialFrame` values, in time order."""
        return [
            TrialFrame(
                float(self.t_s[k]), self.phase[k], self.T_w2g[k], self.joint_q[k], self.T_w2o[k]
            )
            for k in range(len(self))
        ]

    @classmethod
    def from_frames(
        cls, frames: list[TrialFrame], joint_names: tuple[str, ...] = ()
    ) -> TrialRecording:
        """The recording of ``frames`` (e.g. the frames streamed while a trial ran)."""
        n_q = len(frames[0].joint_q) if frames else len(joint_names)
        return cls(
            t_s=np.array([f.t_s for f in frames], dtype=np.float64),
            phase=tuple(f.phase for f in frames),
            T_w2g=np.array([f.T_w2g for f in frames], dtype=np.float64).reshape(-1, 4, 4),
            joint_q=np.array([f.joint_q for f in frames], dtype=np.float64).reshape(-1, n_q),
            T_w2o=np.array([f.T_w2o for f in frames], dtype=np.float64).reshape(-1, 4, 4),
            joint_names=tuple(joint_names),
        )

    def to_json_dict(self) -> dict[str, Any]:
        return {
            "format": "graspbench.TrialRecording",
            "format_version": 1,
            "units": "metres, radians, seconds; poses are row-major 4x4 in the world frame",
            "joint_names": list(self.joint_names),
            "t_s": self.t_s.tolist(),
            "phase": list(self.phase),
            "T_w2g": self.T_w2g.tolist(),
            "joint_q": self.joint_q.tolist(),
            "T_w2o": self.T_w2o.tolist(),
        }

    def save_json(self, path: str | Path) -> Path:
        path = Path(path)
        atomic_write_text(path, json.dumps(self.to_json_dict()))
        return path

    @classmethod
    def from_json_dict(cls, data: dict[str, Any]) -> TrialRecording:
        if data.get("format") != "graspbench.TrialRecording":
            raise ValueError(f"not a graspbench trial recording (format={data.get('format')!r})")
        return cls(
            t_s=np.asarray(data["t_s"], dtype=np.float64),
            phase=tuple(data["phase"]),
            T_w2g=np.asarray(data["T_w2g"], dtype=np.float64).reshape(-1, 4, 4),
            joint_q=np.asarray(data["joint_q"], dtype=np.float64),
            T_w2o=np.asarray(data["T_w2o"], dtype=np.float64).reshape(-1, 4, 4),
            joint_names=tuple(data.get("joint_names", ())),
        )

"""The settings a results store was run with: :class:`StoreSettings`, and their JSON in store.json.

A store's rows depend on the candidates (how many, which seed, collision-filtered or not) and on
the ``[trial]`` settings; the experiment config writes them into ``store.json`` when a run opens
the store (``settings[<config hash>]``), and everything that re-runs a stored trial (the
inspector, ``graspbench trial``) reads them back from there, so a re-run is the stored trial.
The JSON form is the one :func:`graspbench_core.config.config_hash` hashes: changing
:meth:`StoreSettings.to_json` changes every config hash.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .object_masses import resolve_object_mass_kg

if TYPE_CHECKING:
    from .trial_settings import TrialSettings

__all__ = ["StoreSettings", "TrialValue"]

TrialValue = bool | int | float | str
"""A ``[trial]`` value: a number, or a string such as ``object_mass = "ycb"``."""


@dataclass(frozen=True)
class StoreSettings:
    """The results-changing settings of one experiment (what its config hash covers)."""

    n_candidates: int
    """Candidates sampled per (mesh source, gripper, object)."""
    seed: int
    """The experiment's sampling seed (each candidate set's own seed is derived from it)."""
    collision_free: bool = False
    """Candidates whose palm or fingers are inside the object were dropped (the paper keeps
    them)."""
    trial: Mapping[str, TrialValue] = field(default_factory=dict)
    """The ``[trial]`` overrides by :class:`~graspbench_core.trial_settings.TrialSettings` field
    name, with ``object_mass`` (kg, or ``"ycb"``) unresolved."""
    hash_version: int | None = None
    """The config-hash version that wrote them (None: not a config's, e.g. the inspector's
    results cache)."""
    source: str = ""
    """Who wrote them, when not an experiment config (``""``: a config)."""

    def to_json(self) -> dict[str, Any]:
        """The JSON-ready form stored in ``store.json`` (and hashed by ``config_hash``)."""
        out: dict[str, Any] = {}
        if self.hash_version is not None:
            out["hash_version"] = self.hash_version
        out["sampling"] = {
            "n_candidates": self.n_candidates,
            "seed": self.seed,
            "collision_free": self.collision_free,
        }
        out["trial"] = dict(self.trial)
        if self.source:
            out["source"] = self.source
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any], *, where: str = "store.json") -> StoreSettings:
        """Parse :meth:`to_json`'s form; a field of the wrong type raises ``ValueError`` naming
        ``where`` and the field. Settings from before ``collision_free`` existed read as False."""

        def bad(key: str, expected: str, value: object) -> ValueError:
            return ValueError(f"{where}: settings.{key}: expected {expected}, got {value!r}")

        if not isinstance(data, Mapping):
            raise bad("", "a table", data)
        sampling = data.get("sampling")
        if not isinstance(sampling, Mapping):
            raise bad("sampling", "a table with n_candidates and seed", sampling)
        n, seed = sampling.get("n_candidates"), sampling.get("seed", 0)
        if isinstance(n, bool) or not isinstance(n, int):
            raise bad("sampling.n_candidates", "an integer", n)
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise bad("sampling.seed", "an integer", seed)
        collision_free = sampling.get("collision_free", False)
        if not isinstance(collision_free, bool):
            raise bad("sampling.collision_free", "true or false", collision_free)
        trial = data.get("trial") or {}
        if not isinstance(trial, Mapping):
            raise bad("trial", "a table of trial settings", trial)
        version = data.get("hash_version")
        if version is not None and (isinstance(version, bool) or not isinstance(version, int)):
            raise bad("hash_version", "an integer", version)
        return cls(
            n_candidates=n,
            seed=seed,
            collision_free=collision_free,
            trial=dict(trial),
            hash_version=version,
            source=str(data.get("source", "")),
        )

    def trial_overrides(self, obj_id: int | None = None) -> dict[str, TrialValue]:
        """The ``[trial]`` overrides of a trial on object ``obj_id``: ``object_mass`` resolved
        to ``object_mass_kg`` for that object (left out without an object)."""
        out = dict(self.trial)
        mass = out.pop("object_mass", None)
        if mass is not None and obj_id is not None:
            out["object_mass_kg"] = resolve_object_mass_kg(mass, obj_id)
        return out

    def unknown_trial_keys(self) -> list[str]:
        """``[trial]`` keys this version's :class:`TrialSettings` does not have (a store
        written by another version)."""
        from .trial_settings import TrialSettings

        known = {f.name for f in dataclasses.fields(TrialSettings)} | {"object_mass"}
        return sorted(set(self.trial) - known)

    def trial_settings(self, obj_id: int | None = None, **extra: TrialValue) -> TrialSettings:
        """The :class:`TrialSettings` of a trial on ``obj_id`` in this store (``extra``
        overrides on top, e.g. ``early_lift_end=False``); keys this version does not know are
        left out (:meth:`unknown_trial_keys` names them)."""
        from .trial_settings import TrialSettings, trial_settings_from

        known = {f.name for f in dataclasses.fields(TrialSettings)}
        kept = {k: v for k, v in self.trial_overrides(obj_id).items() if k in known}
        return trial_settings_from({**kept, **extra})

    def differences(
        self, other: StoreSettings, *, mine: str = "this", theirs: str = "other"
    ) -> list[str]:
        """``[table] key: <mine> value, <theirs> value`` for every sampling or ``[trial]``
        setting that differs (``(default)`` where one leaves it out)."""
        out = []
        ours, their = self.to_json(), other.to_json()
        for table in ("sampling", "trial"):
            a, b = ours.get(table) or {}, their.get(table) or {}
            for key in sorted(set(a) | set(b)):
                if a.get(key) != b.get(key):
                    out.append(
                        f"[{table}] {key}: {mine} {a.get(key, '(default)')!r}, "
                        f"{theirs} {b.get(key, '(default)')!r}"
                    )
        return out

"""Object masses for the physics: a uniform default, or each YCB-V object's measured mass.

The measured masses ship with the package (``data/ycb_object_masses.csv``, from the YCB object
set paper, Calli et al., IEEE Robotics & Automation Magazine 2015). This module owns that file:
it reads and checks it.
"""

from __future__ import annotations

import csv
import functools
import io
import math
from importlib import resources

__all__ = ["YCB_MASS_FILE", "resolve_object_mass_kg", "ycb_masses_kg"]

YCB_MASS_FILE = "data/ycb_object_masses.csv"
"""The packaged table, relative to the ``graspbench_core`` package."""


@functools.cache
def ycb_masses_kg() -> dict[int, float]:
    """BOP ycbv ``obj_id`` -> measured mass (kg) of the 21 YCB-V objects."""
    text = resources.files("graspbench_core").joinpath(YCB_MASS_FILE).read_text("utf-8")
    rows = [line for line in io.StringIO(text) if not line.startswith("#")]
    out: dict[int, float] = {}
    for lineno, row in enumerate(csv.DictReader(rows), start=2):
        try:
            obj_id, mass = int(row["obj_id"]), float(row["mass_kg"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{YCB_MASS_FILE}: data row {lineno}: {exc}") from exc
        if not (math.isfinite(mass) and mass > 0):
            raise ValueError(f"{YCB_MASS_FILE}: obj_id {obj_id}: mass {mass} is not positive")
        out[obj_id] = mass
    return out


def resolve_object_mass_kg(value: float | str, obj_id: int) -> float:
    """The mass (kg) of object ``obj_id`` for a config's ``object_mass`` value.

    ``value`` is a positive number of kilograms (the same for every object) or ``"ycb"`` (the
    object's measured YCB mass). Raises ``ValueError`` for anything else, or for ``"ycb"`` with
    an object id that is not a YCB-V object.
    """
    if isinstance(value, str):
        if value != "ycb":
            raise ValueError(f"object_mass: expected a mass in kg or 'ycb', got {value!r}")
        masses = ycb_masses_kg()
        if obj_id not in masses:
            raise ValueError(
                f"object_mass = 'ycb': object {obj_id} is not a YCB-V object (ids "
                f"{min(masses)}-{max(masses)}); give a mass in kg instead"
            )
        return masses[obj_id]
    if isinstance(value, bool) or not (math.isfinite(float(value)) and float(value) > 0):
        raise ValueError(f"object_mass: expected a positive mass in kg, got {value!r}")
    return float(value)

"""The experiment file's reference: every key of the TOML ``graspbench run CONFIG`` takes, with
its type, default, unit and meaning, as data (:func:`reference`), rendered as the Markdown page
``docs/config.md`` (:func:`render_markdown`) and as a complete, commented example file
(:func:`example_toml`).

:mod:`graspbench_core.config` reads and checks the file; this module only describes it. The
``[trial]`` keys are not listed here by hand: their names, types, defaults and accepted ranges
come from :class:`~graspbench_core.TrialSettings` itself (the ranges by asking it which values it
refuses); only their units and meanings are written here (:data:`TRIAL_SETTING_DOCS`).
``tests/test_config_reference.py`` checks that the keys listed equal the keys
:func:`~graspbench_core.config.load_config` accepts, that every default is the one it applies,
that ``docs/config.md`` is :func:`render_markdown`'s output and that the example loads.

Regenerate the page with ``graspbench config --reference > docs/config.md`` (``make docs``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import textwrap
import typing
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from .config import MAX_CANDIDATES, MAX_INT32
from .grippers import GRIPPER_NAMES
from .meshes import MESH_SUFFIXES
from .tolerances import tol
from .vocabulary import CONDITIONS

__all__ = [
    "EXAMPLE_LAYOUT",
    "MINIMAL_EXAMPLE",
    "MOVABLE_TO_DATASET",
    "TRIAL_SETTING_DOCS",
    "ConfigKey",
    "ConfigTable",
    "example_toml",
    "reference",
    "render_markdown",
    "toml_value",
    "trial_keys",
]

TomlValue = bool | int | float | str | list[Any]


@dataclass(frozen=True)
class ConfigKey:
    """One key of the experiment file."""

    name: str
    """The key as written in the TOML (``<name>``: a name of the user's choice)."""
    type: str
    """The value it takes, in words, with its accepted range (``float > 0``)."""
    meaning: str
    """What it does (Markdown: code in backticks)."""
    unit: str = ""
    """Unit of the value (``m``, ``s``, ``kg``, ...), empty when it has none."""
    default: TomlValue | None = None
    """The value in force when the key is left out; None when it is required or has none."""
    required: bool = False
    """``load_config`` refuses a file without it."""
    absent: str = ""
    """What leaving out an optional key without a default means."""
    example: TomlValue | None = None
    """The value the example file shows (None: :attr:`default`)."""
    example_key: str = ""
    """The key the example file writes (for ``<name>`` keys; empty: :attr:`name`)."""
    commented: bool = False
    """The example file shows the key commented out (an optional key that needs a path, one
    that excludes another, or a ``[trial]`` setting: uncomment what you change)."""
    attribute: str = ""
    """The :class:`~graspbench_core.config.ExperimentConfig` field that holds the loaded value
    (empty when there is none: the ``[trial]`` settings are in ``trial_overrides``)."""

    @property
    def example_value(self) -> TomlValue:
        value = self.default if self.example is None else self.example
        assert value is not None, f"{self.name}: no example value"
        return value

    @property
    def default_text(self) -> str:
        """The default as the reference shows it."""
        if self.required:
            return "required"
        if self.default is None:
            return "not set"
        return f"`{toml_value(self.default)}`"


@dataclass(frozen=True)
class ConfigTable:
    """One table of the experiment file (or its top level)."""

    name: str
    """``""`` for the top level, else the table's name (``sampling``)."""
    header: str
    """How it is written: ``[sampling]``, ``[[estimators]]`` (empty for the top level)."""
    required: bool
    """``load_config`` refuses a file without it."""
    meaning: str
    """What it holds (Markdown)."""
    keys: tuple[ConfigKey, ...]
    open_keys: bool = False
    """Keys other than those listed are accepted (``[mesh_sources]``: ``<name>`` keys)."""
    extra_examples: tuple[tuple[tuple[str, TomlValue], ...], ...] = ()
    """``[[estimators]]``: further tables the example file writes, as ``(key, value)`` pairs."""
    commented: bool = False
    """The example file shows the whole table commented out (it needs data of its own)."""

    def key(self, name: str) -> ConfigKey:
        """The key called ``name`` (``KeyError`` naming the known keys otherwise)."""
        for k in self.keys:
            if k.name == name:
                return k
        raise KeyError(f"[{self.name}] has no key {name!r}; known: {[k.name for k in self.keys]}")


MOVABLE_TO_DATASET = ("objects", "grippers", "conditions")
"""Top-level keys that may be keys of ``[dataset]`` instead (not both)."""

TRIAL_SETTING_DOCS: dict[str, tuple[str, str]] = {
    "time_step_s": ("s", "Physics time step."),
    "solver_iterations": ("", "PyBullet solver iterations per step."),
    "object_friction": (
        "",
        "Lateral friction coefficient of the object (the gripper's links have 1.0).",
    ),
    "object_mass_kg": (
        "kg",
        "Mass of every object (`object_mass` sets it per object instead).",
    ),
    "gravity_m_s2": ("m/s²", "Gravity along world z (negative: down), switched on for the lift."),
    "approach_distance_m": (
        "m",
        "Pre-grasp pose: the target backed off this far along the approach axis (`-z_g`).",
    ),
    "approach_check_step_m": (
        "m",
        "Spacing of the kinematic collision checks from the pre-grasp pose to the target.",
    ),
    "open_margin_m": (
        "m",
        '`opening = "grasp_width"`: the jaws open to the grasp width plus this margin (clamped '
        "to the gripper's range).",
    ),
    "opening": (
        "",
        "How far the jaws open before the approach: `grasp_width` (the grasp width plus "
        "`open_margin_m`, PROTOCOL.md), `full` (the gripper's whole range, as the published "
        "code's benchmark stage does) or `published_code` (1.1 x the grasp width, clamped to "
        "10-100 % of the range, as its grasp-library stage's code says) or `published_sweep` "
        "(0.8 of the range: what its headless sweep does, where the width does not reach the "
        "trial).",
    ),
    "contact_fingers": (
        "",
        "Fingers that must touch the object for contact after closing and for a held object at "
        "the end (PROTOCOL.md: 2; the published code's grasp-library stage: 1).",
    ),
    "success_rule": (
        "",
        "`lifted` (the paper: the object is still held by two fingers after the lift and the "
        "hold, however much it moved in the hand) or `held_still` (also `slipped` when it moved "
        "more than `slip_translation_m` or turned more than `slip_rotation_deg` in the hand "
        "since closing).",
    ),
    "settle_before_close_s": (
        "s",
        "Simulated time with the gripper at the target before it closes (the fast protocol "
        "skips it when nothing touches).",
    ),
    "close_time_s": (
        "s",
        "Closing time limit (the reference protocol closes this long; the fast one stops when "
        "the fingers stall).",
    ),
    "settle_after_close_s": (
        "s",
        "Simulated time after the close, gravity still off (the fast protocol skips it when the "
        "object rests in the hand).",
    ),
    "gravity_settle_s": (
        "s",
        "Simulated time after gravity is switched on, before the lift (the fast protocol ends "
        "it when the object rests).",
    ),
    "lift_height_m": ("m", "How far the mount lifts the gripper (smoothstep profile)."),
    "lift_speed_m_s": ("m/s", "Lift speed: the lift takes `lift_height_m / lift_speed_m_s`."),
    "hold_time_s": (
        "s",
        "Time at the top of the lift; the object then still held by two fingers is a `success`, "
        "otherwise `slipped`.",
    ),
    "stall_window_s": (
        "s",
        "Fast protocol: the fingers have stalled when the driver moved less than "
        "`stall_speed_fraction` of its speed over this window.",
    ),
    "hold_rest_s": (
        "s",
        "Fast protocol: the window of the at-rest test (two consecutive windows of mean poses "
        "of the object in the gripper).",
    ),
    "lost_check_every_steps": (
        "steps",
        "Fast protocol: how often the lift and the hold look for a lost object.",
    ),
    "early_drop": (
        "",
        "Fast protocol: what ends the lift or the hold early as `slipped`: `clear_of_gripper` "
        "(no part of the gripper within `dropped_clearance_m` of the object: lost for good) or "
        "`fewer_than_two_fingers` (the earlier rule; the reference judges fingers at the end "
        "only).",
    ),
    "dropped_clearance_m": (
        "m",
        'Fast protocol, `early_drop = "clear_of_gripper"`: an object with no part of the '
        "gripper within this is dropped for good. At least `contact_distance_m`.",
    ),
    "record_rate_hz": (
        "Hz",
        "Sampling rate of trial recordings (every phase change and the end add one sample each).",
    ),
    "protocol": (
        "",
        "`fast` (the world of an object and gripper is built once and restored; early stops), "
        "`reference` (a fresh world per trial, every phase at its full length) or "
        "`published_code` (the published code's trial: spawned at the grasp pose without an "
        "approach, the collision judged after the first settle, contact after closing, after "
        "the gravity settle and at the end). `published_code` also changes the defaults of "
        "the other `[trial]` keys to that code's: `approach_distance_m = 0`, `opening = "
        '"published_code"`, `contact_fingers = 1`, `penetration_depth_m = 0.001`, '
        "`lift_height_m = 0.1` in 0.633 s, `hold_time_s = 0.05`, `object_mass_kg = 0.1`; keys "
        "given in the file still override them.",
    ),
    "early_lift_end": (
        "",
        "Fast protocol: end the lift and the hold as soon as the object rests in the hand; "
        "`false` runs the whole lift and hold (as the inspector's replays do).",
    ),
    "contact_distance_m": ("m", "Closer than this counts as touching."),
    "penetration_depth_m": (
        "m",
        "A gripper-object penetration deeper than this on the approach (the published code's "
        "protocol: after the first settle) is a `collision`.",
    ),
    "far_from_object_m": (
        "m",
        "A gripper at the target with no part within this of the object closes on nothing: "
        "`no_contact` at once, without simulating the close.",
    ),
    "slip_translation_m": (
        "m",
        '`success_rule = "held_still"`: the object moved more than this in the gripper since '
        "closing is `slipped`.",
    ),
    "slip_rotation_deg": (
        "deg",
        '`success_rule = "held_still"`: the object turned more than this in the gripper since '
        "closing is `slipped`.",
    ),
    "explode_speed_m_s": (
        "m/s",
        "An object faster than this is a physics blow-up: `error`.",
    ),
    "rest_speed_m_s": (
        "m/s",
        "Fast protocol: the object's mean position in the gripper drifting slower than this "
        "counts as at rest.",
    ),
    "rest_turn_rate_rad_s": (
        "rad/s",
        "Fast protocol: the object's mean orientation in the gripper turning slower than this "
        "counts as at rest.",
    ),
    "stall_speed_fraction": (
        "",
        "Fast protocol: the fingers have stalled when the driver moved less than this fraction "
        "of its closing speed over `stall_window_s`.",
    ),
    "robust_shift_m": (
        "m",
        "Library stage, knife-edge check: each library success is run again shifted this far "
        "along its closing axis (`x_g`); 0 skips it. Changes the stored `robust` column.",
    ),
    "robust_turn_deg": (
        "deg",
        "Library stage, knife-edge check: each library success is run again turned this far "
        "about its approach axis (`z_g`); 0 skips it. Changes the stored `robust` column.",
    ),
    "near_query": (
        "",
        "How the trial asks whether the gripper at the target is within `far_from_object_m` of "
        "the object: `staged` (within 1 cm, then 5 cm, then `far_from_object_m`) or `single` "
        "(one query). Same answer; staged is cheaper.",
    ),
}
"""``[trial]`` setting -> (unit, meaning): the words the settings dataclass cannot give. One
entry per :class:`~graspbench_core.TrialSettings` field (the tests check it)."""


def toml_value(value: TomlValue) -> str:
    """``value`` written as TOML (floats round-trip exactly: ``repr``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def _code_list(values: Iterable[str]) -> str:
    return ", ".join(f"`{v}`" for v in values)


def _top_keys() -> tuple[ConfigKey, ...]:
    return (
        ConfigKey(
            "objects",
            "list of integers >= 1",
            "BOP object ids to run, each listed once. Every mesh source must hold a mesh of "
            "each. May be a key of `[dataset]` instead.",
            required=True,
            example=[1, 4, 6],
            attribute="objects",
        ),
        ConfigKey(
            "grippers",
            'list of strings, or `"best"`',
            f"Grippers to run, each listed once; known: {_code_list(GRIPPER_NAMES)}. "
            '`"best"`: libraries for all nine, each object evaluated with its best one '
            '(`[evaluation] gripper = "best"`). May be a key of `[dataset]` instead.',
            required=True,
            example=["franka", "robotiq_2f_85"],
            attribute="grippers",
        ),
        ConfigKey(
            "gripper_assets",
            "string (folder)",
            "Gripper model folder holding `<gripper>/model.urdf` for every listed gripper (the "
            "burg-toolkit layout): a gripper missing from it is refused, not looked up "
            "elsewhere.",
            absent="the default lookup: `$GRASPBENCH_GRIPPERS`, else the embedded models",
            example="grippers",
            commented=True,
            attribute="gripper_assets",
        ),
        ConfigKey(
            "conditions",
            "list of strings",
            f"Which conditions to evaluate, each listed once: {_code_list(CONDITIONS)} (grasps "
            "planned on -> pose estimated against). `gt->gt` pairs with the estimators whose "
            "`mesh` is `gt`, the other two with those using a reconstruction (`recon->recon` "
            "plans the grasps on that reconstruction); each listed condition needs one such "
            "estimator. `[]`: build the grasp libraries only (S_gen). May be a key of "
            "`[dataset]` instead.",
            required=True,
            example=list(CONDITIONS),
            attribute="conditions",
        ),
    )


def _trial_type(settings_cls: type, name: str, default: object, hint: object) -> str:
    """The value a ``[trial]`` setting takes, with the range ``settings_cls`` accepts (found by
    asking it: a value it refuses raises ``ValueError``)."""

    def accepts(value: object) -> bool:
        try:
            settings_cls(**{name: value})
        except ValueError:
            return False
        return True

    if typing.get_origin(hint) is typing.Literal:
        return " or ".join(f"`{toml_value(v)}`" for v in typing.get_args(hint))
    if isinstance(default, bool):
        return "boolean"
    if isinstance(default, int):
        low = 0 if accepts(0) else 1
        high = next((h for h in (2, 3, 10, 100) if not accepts(h + 1)), MAX_INT32)
        return f"integer {low} .. {high:,}"
    if isinstance(default, float):
        bounded = {"time_step_s": (tol.min_time_step_s, tol.max_time_step_s)}
        if name in bounded:
            lo, hi = bounded[name]
            return f"float {lo:g} .. {hi:g}"
        if not accepts(0.0):
            return "float < 0" if accepts(-1.0) else "float > 0"
        if not accepts(-1.0):
            return "float >= 0"
        return "float"
    return "string"


def trial_keys() -> tuple[ConfigKey, ...]:
    """The ``[trial]`` keys: every :class:`~graspbench_core.TrialSettings` field (name, type,
    range and default from the dataclass; unit and meaning from :data:`TRIAL_SETTING_DOCS`), and
    ``object_mass`` after ``object_mass_kg``."""
    from . import TrialSettings
    from .object_masses import ycb_masses_kg

    hints = typing.get_type_hints(TrialSettings)
    masses = ycb_masses_kg()
    out: list[ConfigKey] = []
    for f in dataclasses.fields(TrialSettings):
        if not f.init:
            continue
        unit, meaning = TRIAL_SETTING_DOCS.get(f.name, ("", "(not documented)"))
        out.append(
            ConfigKey(
                f.name,
                _trial_type(TrialSettings, f.name, f.default, hints[f.name]),
                meaning,
                unit=unit,
                default=f.default,  # type: ignore[arg-type]
                # commented out: written out, even at its default, a setting enters the store's
                # config hash, and a file that leaves it out would no longer match the store
                commented=True,
            )
        )
        if f.name == "object_mass_kg":
            out.append(
                ConfigKey(
                    "object_mass",
                    'float > 0 or `"ycb"`',
                    'Mass of each object: a number (kg) for every object, or `"ycb"` for '
                    "each object's measured mass (the YCB object set paper, Calli et al. 2015; "
                    f"YCB-V object ids {min(masses)}-{max(masses)} only). Not together with "
                    "`object_mass_kg`.",
                    unit="kg",
                    absent="`object_mass_kg` for every object",
                    example="ycb",
                    commented=True,
                    attribute="object_mass",
                )
            )
    return tuple(out)


def reference() -> tuple[ConfigTable, ...]:
    """Every table of the experiment file, the top level first, in the order a file has them."""
    suffixes = "|".join(s.lstrip(".") for s in MESH_SUFFIXES)
    return (
        ConfigTable(
            "",
            "",
            True,
            "Keys before the first table (a TOML rule).",
            _top_keys(),
        ),
        ConfigTable(
            "dataset",
            "[dataset]",
            True,
            "The BOP dataset whose ground truth the estimates are judged against. "
            f"{_code_list(MOVABLE_TO_DATASET)} may be keys of this table instead of top-level "
            "keys (not both).",
            (
                ConfigKey(
                    "root",
                    "string (folder)",
                    "The BOP dataset folder.",
                    required=True,
                    example="ycbv",
                    attribute="dataset_root",
                ),
                ConfigKey(
                    "split",
                    "string",
                    "The split folder `<root>/<split>` holding "
                    "`<scene_id>/{scene_gt,scene_camera,scene_gt_info}.json`.",
                    required=True,
                    example="test",
                    attribute="split",
                ),
            ),
        ),
        ConfigTable(
            "mesh_sources",
            "[mesh_sources]",
            True,
            "The meshes grasps are planned on and poses were estimated against: the GT models "
            "and one folder per reconstruction method. A folder holds "
            f"`obj_{{id:06d}}.{{{suffixes}}}` for every object (BOP model frame, mm). A "
            "relative folder is looked up next to the experiment file first, then in the "
            "dataset root.",
            (
                ConfigKey(
                    "gt",
                    "string (folder)",
                    "The dataset's object models, with their `models_info.json` (diameters, "
                    "symmetries).",
                    required=True,
                    example="models",
                ),
                ConfigKey(
                    "<name>",
                    "string (folder)",
                    "A reconstruction method's meshes (no `models_info.json` needed); the key is "
                    "its name in "
                    "`[[estimators]] mesh` and in the results. Names use letters, digits, "
                    '`_ + -`, no dots; quote a name with a `+` (`"ngp+depth" = ...`).',
                    absent="no reconstruction: `gt->gt` only",
                    example="recon/instant_ngp",
                    example_key="instant_ngp",
                ),
            ),
            open_keys=True,
        ),
        ConfigTable(
            "published_assets",
            "[published_assets]",
            False,
            "The published code's released assets read in their own layout "
            "(`<root>/<Method>/meshes/obj_NNNNNN.obj` in metres, "
            "`<root>/<Method>/pose_estimates/<Estimator>.csv`; `graspbench data fetch "
            "published-assets` downloads them): every reconstruction method becomes a mesh "
            "source of its name (converted once to mm in the cache), every CSV an estimator: "
            "`<Estimator>` on `gt` from `GT/`, `<Estimator>-<Method>` on a reconstruction. The "
            "ground truth stays `[mesh_sources] gt` (the release's `GT/meshes` are not read).",
            (
                ConfigKey(
                    "root",
                    "string (folder)",
                    "The release's `assets/ycbv` folder (holds `GT/`, `BakedSDF/`, ...).",
                    required=True,
                    example="assets/ycbv",
                ),
                ConfigKey(
                    "methods",
                    "list of strings",
                    "The method folders to read (`GT` for its estimates only).",
                    absent="every method folder found",
                    example=["GT", "BakedSDF"],
                ),
                ConfigKey(
                    "estimators",
                    "list of strings",
                    "The estimators (CSV names without `.csv`) to read in each method.",
                    absent="every CSV found",
                    example=["FoundationPose", "MegaPose"],
                ),
            ),
            commented=True,
        ),
        ConfigTable(
            "estimators",
            "[[estimators]]",
            False,
            "One table per pose estimator. Without any, only `conditions = []` (the grasp "
            "libraries alone) loads.",
            (
                ConfigKey(
                    "name",
                    "string",
                    "The estimator's name in the results store, `graspbench status` and "
                    "`compare`; letters, digits, `_ . + -`, each name once.",
                    required=True,
                    example="gdrnpp",
                ),
                ConfigKey(
                    "mesh",
                    "string",
                    "The mesh source it estimated poses against: `gt`, or a reconstruction's "
                    "name from `[mesh_sources]`.",
                    required=True,
                    example="gt",
                ),
                ConfigKey(
                    "results",
                    "string (file)",
                    "Its BOP results CSV (`scene_id,im_id,obj_id,score,R,t,time`; `t` in mm), "
                    "relative to the experiment file's folder.",
                    required=True,
                    example="results/gdrnpp_ycbv-test.csv",
                ),
            ),
            extra_examples=(
                (
                    ("name", "foundationpose_ngp"),
                    ("mesh", "instant_ngp"),
                    ("results", "results/foundationpose-ngp_ycbv-test.csv"),
                ),
            ),
        ),
        ConfigTable(
            "sampling",
            "[sampling]",
            False,
            "The antipodal grasp candidates of every (mesh source, gripper, object) library. "
            "In the store's config hash.",
            (
                ConfigKey(
                    "n_candidates",
                    f"integer 1 .. {MAX_CANDIDATES:,}",
                    "Candidates sampled per library; each is one library trial.",
                    default=5000,
                    attribute="n_candidates",
                ),
                ConfigKey(
                    "seed",
                    "integer >= 0",
                    "Seed of the sampler (each library's seed is derived from it, its mesh "
                    "source, gripper and object): same seed, same candidates.",
                    default=0,
                    attribute="seed",
                ),
                ConfigKey(
                    "collision_free",
                    "boolean",
                    "`true`: drop candidates whose palm or fingers are inside the object. The "
                    "paper keeps them (they end as `collision`).",
                    default=False,
                    attribute="collision_free",
                ),
            ),
        ),
        ConfigTable(
            "evaluation",
            "[evaluation]",
            False,
            "How instances are scored.",
            (
                ConfigKey(
                    "gripper",
                    '`"all"` or `"best"`',
                    "Which grippers evaluate an object: `all` (every gripper of `grippers`) or "
                    "`best` (the one with the highest S_gen on the object's library, a tie "
                    "broken by the order of `grippers`; the published code's `--gripper "
                    "auto`). The choice is recorded in the store's plan; `graspbench status` "
                    "lists it.",
                    default="all",
                    attribute="evaluation_gripper",
                ),
                ConfigKey(
                    "missing",
                    '`"fail"` or `"skip"`',
                    "An instance the estimator has no estimate for: `fail` (the paper: its "
                    "est rows say `missed`, S_est 0) or `skip` (no rows).",
                    default="fail",
                    attribute="missing",
                ),
            ),
        ),
        ConfigTable(
            "trial",
            "[trial]",
            False,
            "Overrides of the trial settings (`graspbench_core.TrialSettings`; PROTOCOL.md, "
            '"One trial"). Units are in the names (`_s` seconds, `_m` metres, '
            "`_deg` degrees, `_kg`, `_hz`); an integer is accepted for a float. Every value is "
            "checked at load. In the store's config hash: a key written out, even at its "
            "default, makes a store made without it refuse the file (unless `--force`), so "
            "leave out what you do not change.",
            trial_keys(),
        ),
        ConfigTable(
            "output",
            "[output]",
            True,
            "Where the results go.",
            (
                ConfigKey(
                    "store",
                    "string (folder)",
                    "The results store folder (created; a run resumes into it). Not a file.",
                    required=True,
                    example="results_store",
                    attribute="store",
                ),
            ),
        ),
    )


MINIMAL_EXAMPLE = """\
objects = [1, 4, 6]
grippers = ["franka"]
conditions = ["gt->gt"]

[dataset]
root = "ycbv"
split = "test"

[mesh_sources]
gt = "models"

[[estimators]]
name = "gdrnpp"
mesh = "gt"
results = "results/gdrnpp_ycbv-test.csv"

[output]
store = "results_store"
"""
"""The smallest useful experiment: the GT meshes, one estimator, everything else at its
default (the layout of :data:`EXAMPLE_LAYOUT`, without the reconstruction)."""

EXAMPLE_LAYOUT = """\
experiment.toml
ycbv/models/                     the GT meshes obj_000001.ply ... and models_info.json
ycbv/test/                       the BOP split: 000048/scene_gt.json ...
recon/instant_ngp/               a reconstruction: obj_000001.ply ...
results/gdrnpp_ycbv-test.csv     the estimators' BOP results CSVs
results/foundationpose-ngp_ycbv-test.csv
"""
"""The folder the examples' relative paths assume."""


def _comment(text: str, width: int = 100) -> list[str]:
    """``text`` as ``# `` comment lines (Markdown backticks dropped)."""
    return textwrap.wrap(
        text.replace("`", ""),
        width=width,
        initial_indent="# ",
        subsequent_indent="# ",
        break_on_hyphens=False,
    )


def _key_lines(key: ConfigKey) -> list[str]:
    facts = [key.type.replace("`", "") + (f" [{key.unit}]" if key.unit else "")]
    if key.required:
        facts.append("required")
    elif key.default is not None:
        facts.append(f"default {toml_value(key.default)}")
    else:
        facts.append(f"not set: {key.absent.replace('`', '')}")
    assignment = f"{key.example_key or key.name} = {toml_value(key.example_value)}"
    return [
        "",
        *_comment(key.meaning),
        *_comment("; ".join(facts)),
        f"# {assignment}" if key.commented else assignment,
    ]


def example_toml() -> str:
    """A complete experiment file: every key with its default (required ones with an example
    value), each with a comment on its type, unit and meaning. ``load_config`` accepts it in a
    folder laid out as :data:`EXAMPLE_LAYOUT`; the keys that need a folder of their own or
    exclude another are commented out."""
    lines = [
        "# A graspbench experiment: `graspbench run experiment.toml`. Every key is listed with",
        "# its default (`graspbench config --example`; the reference is docs/config.md). Paths",
        "# are relative to this file's folder, laid out as:",
        "#",
        *[f"#   {row}".rstrip() for row in EXAMPLE_LAYOUT.splitlines()],
        "",
    ]
    for table in reference():
        if table.header:
            lines += ["", ""]
            status = "required" if table.required else "optional"
            lines += _comment(f"{table.header} ({status}). {table.meaning}")
            lines.append(f"# {table.header}" if table.commented else table.header)
        for key in table.keys:
            lines += _key_lines(
                dataclasses.replace(key, commented=True) if table.commented else key
            )
        for extra in table.extra_examples:
            lines += ["", table.header, *[f"{k} = {toml_value(v)}" for k, v in extra]]
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _markdown_table(table: ConfigTable) -> list[str]:
    rows = ["| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
    for k in table.keys:
        meaning = k.meaning + (f" Not set: {k.absent}." if k.absent else "")
        cells = (f"`{k.name}`", k.type, k.default_text, k.unit, meaning)
        rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return rows


def render_markdown() -> str:
    """The reference page ``docs/config.md``: every table and key of the experiment file, a
    minimal example and the complete one of :func:`example_toml`."""
    out = [
        "# The experiment file",
        "",
        "<!-- Generated from graspbench_core/config_reference.py by "
        "`graspbench config --reference > docs/config.md` (`make docs`). Do not edit: "
        "tests/test_config_reference.py fails when this page and the code differ. -->",
        "",
        "`graspbench run CONFIG` (and `graspbench serve CONFIG`) take one TOML file that says "
        "what to run: which objects, grippers and conditions, the BOP dataset, the meshes, the "
        "pose estimators' results, the sampling, the trial settings and where the results go. "
        "`graspbench_core.config.load_config` reads it and checks it before any work starts:",
        "",
        "- every file and folder it names must exist (the dataset split, a mesh of every object "
        "in every mesh source, the results CSVs and their header);",
        "- unknown tables and keys are refused, so a typo does not pass silently;",
        "- every problem is reported as `file:line: key: what is wrong`.",
        "",
        "Paths are relative to the experiment file's folder (`~` is expanded). Top-level keys "
        "come before the first table. The units of the `[trial]` keys are in their names; BOP "
        "files (meshes, poses) are in millimetres.",
        "",
        "## A minimal experiment",
        "",
        "In a folder laid out as",
        "",
        "```",
        *EXAMPLE_LAYOUT.splitlines(),
        "```",
        "",
        "this runs GDRNPP's estimates of three objects with the Franka hand, grasps planned on "
        "the GT meshes, everything else at its default:",
        "",
        "```toml",
        *MINIMAL_EXAMPLE.splitlines(),
        "```",
        "",
    ]
    for table in reference():
        title = "Top level" if not table.name else f"`{table.header}`"
        status = "Required. " if table.required else "Optional. "
        out += [f"## {title}", "", f"{status if table.name else ''}{table.meaning}", ""]
        out += _markdown_table(table)
        out.append("")
    out += [
        "## The complete example",
        "",
        "`graspbench config --example` prints this file: every key with its default, a "
        "reconstruction and two estimators (the keys that need a folder of their own, or "
        "exclude another, commented out).",
        "",
        "```toml",
        *example_toml().splitlines(),
        "```",
    ]
    return "\n".join(out) + "\n"

"""The experiment file's reference against the loader itself: the keys it lists are the keys
``load_config`` accepts (asked by giving it an unknown key and reading the list it refuses it
with), its defaults are the values ``load_config`` applies, ``docs/config.md`` is its rendering,
and the complete and minimal examples load on the real YCB-V slice."""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

import pytest

from graspbench_core import TrialSettings
from graspbench_core import config as config_module
from graspbench_core.cli import main
from graspbench_core.config import ConfigError, ExperimentConfig, config_hash, load_config
from graspbench_core.config_reference import (
    MINIMAL_EXAMPLE,
    MOVABLE_TO_DATASET,
    TRIAL_SETTING_DOCS,
    ConfigKey,
    ConfigTable,
    example_toml,
    reference,
    render_markdown,
    toml_value,
)

from .conftest import POSE_RESULTS, REPO_ROOT

DOCS_PAGE = REPO_ROOT / "docs" / "config.md"
UNKNOWN = "zz_not_a_key"
TABLES = {t.name: t for t in reference()}
SUFFIX_UNITS = {
    "_s": "s",
    "_m": "m",
    "_m_s": "m/s",
    "_m_s2": "m/s²",
    "_rad_s": "rad/s",
    "_deg": "deg",
    "_hz": "Hz",
    "_kg": "kg",
    "_steps": "steps",
}
"""Unit of a ``[trial]`` setting by the suffix of its name (the longest that matches)."""


@pytest.fixture
def folder(tmp_path: Path, ycbv_dir: Path, grippers_dir: Path) -> Path:
    """A folder laid out as the examples assume, of links to the real data (never copies): the
    YCB-V slice, its Berkeley Poisson reconstructions standing in for ``instant_ngp``, GDRNPP's
    and ZS6D's real results CSVs, the burg-toolkit gripper models."""
    os.symlink(ycbv_dir, tmp_path / "ycbv")
    (tmp_path / "recon").mkdir()
    os.symlink(ycbv_dir / "recon" / "berkeley_poisson", tmp_path / "recon" / "instant_ngp")
    (tmp_path / "results").mkdir()
    for name, real in (
        ("gdrnpp_ycbv-test.csv", "gdrnppso_ycbv-test.csv"),
        ("foundationpose-ngp_ycbv-test.csv", "zs6d_ycbv-test.csv"),
    ):
        os.symlink(POSE_RESULTS / real, tmp_path / "results" / name)
    os.symlink(grippers_dir, tmp_path / "grippers")
    return tmp_path


def write(folder: Path, text: str, name: str = "experiment.toml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def full_key(table: ConfigTable, key: str) -> str:
    """The key as ``ConfigError`` names it."""
    if not table.name:
        return key
    return f"estimators[0].{key}" if table.name == "estimators" else f"{table.name}.{key}"


def edit(text: str, table: ConfigTable, key: ConfigKey, new: str | None) -> str:
    """``text`` with ``key``'s line (active or commented out) in the first ``table`` section
    replaced by ``new`` (None: removed)."""
    written = key.example_key or key.name
    commented = f"# {written} = {toml_value(key.example_value)}"
    lines = text.splitlines()
    section = ""
    for i, line in enumerate(lines):
        if line.startswith("["):
            if section == table.header:
                break  # past the first section of the table
            section = line
        if section == table.header and (line.startswith(f"{written} = ") or line == commented):
            lines[i : i + 1] = [] if new is None else [new]
            return "\n".join(lines) + "\n"
    raise AssertionError(f"{table.header or 'top level'}: no line for {written}")


def insert(text: str, table: ConfigTable, line: str) -> str:
    """``text`` with ``line`` added at the start of the first ``table`` section."""
    if not table.header:
        return f"{line}\n{text}"
    head = f"\n{table.header}\n"
    assert head in text, table.header
    return text.replace(head, f"{head}{line}\n", 1)


def accepted_keys(folder: Path, table: ConfigTable) -> set[str]:
    """The keys ``load_config`` accepts in ``table``: those its error lists for an unknown one."""
    path = write(folder, insert(example_toml(), table, f"{UNKNOWN} = 1"), "probe.toml")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert err.value.key == full_key(table, UNKNOWN), str(err.value)
    found = re.search(r"(?:expected one of|known:) (.+)$", str(err.value))
    assert found, str(err.value)
    return set(found.group(1).split(", "))


def listed_keys(table: ConfigTable) -> set[str]:
    keys = {k.name for k in table.keys if not k.name.startswith("<")}
    if table.name == "":
        keys |= {t.name for t in reference() if t.name}
    if table.name == "dataset":
        keys |= set(MOVABLE_TO_DATASET)
    if table.name == "trial":
        keys -= {"object_mass"}  # taken out before the settings are checked (per object)
    return keys


def as_loaded(value: object) -> object:
    """A TOML value as the ``ExperimentConfig`` holds it."""
    return tuple(value) if isinstance(value, list) else value


def same_config(a: ExperimentConfig, b: ExperimentConfig) -> bool:
    """Equal but for the file they were read from."""
    return dataclasses.replace(a, path=b.path) == b


def effective_trial_settings(cfg: ExperimentConfig) -> TrialSettings:
    return dataclasses.replace(TrialSettings(), **cfg.trial_settings())


def test_the_complete_example_loads_on_the_real_slice(folder: Path, capsys) -> None:
    assert main(["config", "--example"]) == 0
    printed = capsys.readouterr().out
    assert printed == example_toml()
    cfg = load_config(write(folder, printed))
    assert cfg.objects == (1, 4, 6) and cfg.grippers == ("franka", "robotiq_2f_85")
    assert [m.name for m in cfg.mesh_sources] == ["gt", "instant_ngp"]
    assert cfg.mesh_source("gt").folder == (folder / "ycbv" / "models").resolve()
    assert [e.name for e in cfg.estimators] == ["gdrnpp", "foundationpose_ngp"]
    assert [(e.condition, e.estimator, e.planned_on) for e in cfg.evaluations()] == [
        ("gt->gt", "gdrnpp", "gt"),
        ("gt->recon", "foundationpose_ngp", "gt"),
        ("recon->recon", "foundationpose_ngp", "instant_ngp"),
    ]
    assert cfg.gripper_assets is None and cfg.object_mass is None  # commented out
    # every [trial] setting is listed commented out, so the example's store hash is a plain
    # file's: the trial is the default one
    assert cfg.trial_overrides == () and effective_trial_settings(cfg) == TrialSettings()
    assert config_hash(cfg) == config_hash(load_config(write(folder, MINIMAL_EXAMPLE, "m.toml")))
    assert cfg.store == (folder / "results_store").resolve() and not cfg.store.exists()


def test_the_commented_out_keys_load_when_uncommented(folder: Path) -> None:
    top, trial = TABLES[""], TABLES["trial"]
    assets = top.key("gripper_assets")
    assert assets.commented
    text = edit(example_toml(), top, assets, f"gripper_assets = {toml_value(assets.example)}")
    assert load_config(write(folder, text)).gripper_assets == (folder / "grippers").resolve()

    mass = trial.key("object_mass")
    assert mass.commented and mass.example == "ycb"
    text = edit(example_toml(), trial, mass, 'object_mass = "ycb"')
    both = edit(text, trial, trial.key("object_mass_kg"), "object_mass_kg = 0.2")
    with pytest.raises(ConfigError, match="object_mass: given with object_mass_kg"):
        load_config(write(folder, both))  # the two exclude each other, as documented
    cfg = load_config(write(folder, text))
    # object 1, the master chef can: 414 g in the YCB object set paper
    assert cfg.object_mass == "ycb" and cfg.object_mass_kg(1) == pytest.approx(0.414)


def test_the_minimal_example_loads_and_is_the_one_in_the_readme(folder: Path) -> None:
    cfg = load_config(write(folder, MINIMAL_EXAMPLE))
    assert [(e.condition, e.estimator) for e in cfg.evaluations()] == [("gt->gt", "gdrnpp")]
    readme = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    assert f"```toml\n{MINIMAL_EXAMPLE}```" in readme
    assert "(docs/config.md)" in readme and "graspbench config --example" in readme


@pytest.mark.parametrize(
    "table",
    [t for t in reference() if not t.open_keys and not t.commented],  # commented: own tests
    ids=lambda t: t.name or "top",
)
def test_the_listed_keys_are_the_keys_load_config_accepts(folder: Path, table: ConfigTable) -> None:
    assert listed_keys(table) == accepted_keys(folder, table)


def test_mesh_sources_take_any_name_of_the_documented_form(folder: Path) -> None:
    table = TABLES["mesh_sources"]
    assert table.open_keys and table.key("gt").required
    recon = table.key("<name>")
    base = example_toml()
    other = edit(base, table, recon, '"ngp_v2+b-1" = "recon/instant_ngp"')
    other = other.replace('mesh = "instant_ngp"', 'mesh = "ngp_v2+b-1"')
    cfg = load_config(write(folder, other))
    assert [m.name for m in cfg.mesh_sources] == ["gt", "ngp_v2+b-1"]
    dotted = edit(base, table, recon, '"ngp.v2" = "recon/instant_ngp"')
    dotted = dotted.replace('mesh = "instant_ngp"', 'mesh = "ngp.v2"')
    with pytest.raises(ConfigError, match=r"mesh_sources\.ngp\.v2"):
        load_config(write(folder, dotted))  # documented: no dots
    spaced = edit(base, table, recon, '"instant ngp" = "recon/instant_ngp"')
    with pytest.raises(ConfigError, match="letters, digits"):
        load_config(write(folder, spaced))


def test_the_movable_keys_may_live_in_the_dataset_table(folder: Path) -> None:
    top, dataset = TABLES[""], TABLES["dataset"]
    assert set(MOVABLE_TO_DATASET) <= {k.name for k in top.keys}
    text = example_toml()
    for name in MOVABLE_TO_DATASET:
        key = top.key(name)
        text = edit(text, top, key, None)
        text = insert(text, dataset, f"{name} = {toml_value(key.example_value)}")
    moved = load_config(write(folder, text, "moved.toml"))
    assert same_config(moved, load_config(write(folder, example_toml())))


def test_the_trial_keys_are_the_trial_settings_fields_with_their_defaults() -> None:
    fields = {f.name: f.default for f in dataclasses.fields(TrialSettings) if f.init}
    listed = {k.name: k for k in TABLES["trial"].keys}
    assert set(listed) == {*fields, "object_mass"}
    assert set(fields) == set(config_module._known_trial_settings() or {})
    assert set(TRIAL_SETTING_DOCS) == set(fields), "describe every setting in TRIAL_SETTING_DOCS"
    for name, default in fields.items():
        key = listed[name]
        assert key.default == default and type(key.default) is type(default), name
        assert not key.required and key.commented, name
        suffixes = [s for s in SUFFIX_UNITS if name.endswith(s)]
        unit = SUFFIX_UNITS[max(suffixes, key=len)] if suffixes else ""
        assert key.unit == unit, (name, key.unit, unit)
    assert listed["object_mass"].unit == "kg" and listed["object_mass"].default is None


def test_the_documented_trial_ranges_are_the_ones_load_config_enforces(folder: Path) -> None:
    """Each float setting documented ``> 0`` refuses 0, ``>= 0`` accepts 0 and refuses -1,
    ``< 0`` refuses 0, ``lo .. hi`` accepts its ends and refuses beyond them."""
    trial = TABLES["trial"]
    for key in trial.keys:
        bad = {"float > 0": 0.0, "float >= 0": -1.0, "float < 0": 0.0}.get(key.type)
        good = {"float >= 0": 0.0, "float < 0": -1.0}.get(key.type)
        if key.type.startswith("integer 1 .."):
            bad = 0
        if key.type.startswith("float ") and " .. " in key.type:
            lo, hi = (float(x) for x in key.type.removeprefix("float ").split(" .. "))
            for value in (lo / 2, hi * 2):
                text = edit(example_toml(), trial, key, f"{key.name} = {toml_value(value)}")
                with pytest.raises(ConfigError) as err:
                    load_config(write(folder, text))
                assert err.value.key == f"trial.{key.name}", str(err.value)
            bad, good = None, hi
        if bad is None and good is None:
            continue
        if bad is not None:
            text = edit(example_toml(), trial, key, f"{key.name} = {toml_value(bad)}")
            with pytest.raises(ConfigError) as err:
                load_config(write(folder, text))
            assert err.value.key == f"trial.{key.name}", str(err.value)
        if good is not None:
            text = edit(example_toml(), trial, key, f"{key.name} = {toml_value(good)}")
            assert dict(load_config(write(folder, text)).trial_overrides)[key.name] == good


def test_every_required_key_is_refused_when_left_out(folder: Path) -> None:
    for table in reference():
        if table.commented:  # not in the example (tests/test_published_assets.py)
            continue
        for key in table.keys:
            if not key.required:
                continue
            text = edit(example_toml(), table, key, None)
            with pytest.raises(ConfigError) as err:
                load_config(write(folder, text))
            assert err.value.key in (full_key(table, key.name), table.name), str(err.value)
            assert key.name in str(err.value) and "missing" in str(err.value)


def test_every_required_table_is_refused_when_left_out(folder: Path) -> None:
    for table in reference():
        if not table.name:
            continue
        lines = MINIMAL_EXAMPLE.splitlines()
        if table.header not in lines:
            assert not table.required, table.name
            continue
        start = lines.index(table.header)
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), None)
        kept = lines[:start] + (lines[end:] if end is not None else [])
        text = "\n".join(kept) + "\n"
        if table.name == "estimators":
            text = text.replace('conditions = ["gt->gt"]', "conditions = []")
        if table.required:
            with pytest.raises(ConfigError) as err:
                load_config(write(folder, text))
            assert err.value.key.startswith(table.name), str(err.value)
        else:
            load_config(write(folder, text))


def test_every_documented_default_is_the_one_load_config_applies(folder: Path) -> None:
    """The minimal example leaves every optional key out; the complete one, with each optional
    key left out in turn, loads to the same config as with the key at its documented default."""
    minimal = load_config(write(folder, MINIMAL_EXAMPLE, "minimal.toml"))
    full_text = example_toml()
    full = load_config(write(folder, full_text, "full.toml"))
    assert minimal.trial_overrides == () and effective_trial_settings(minimal) == TrialSettings()
    checked = 0
    for table in reference():
        if table.commented:  # not in the example (tests/test_published_assets.py)
            continue
        for key in table.keys:
            if key.required or key.name.startswith("<"):
                continue
            if key.attribute:
                assert getattr(minimal, key.attribute) == as_loaded(key.default), key.name
            if key.commented:
                if table.name == "trial" and key.name != "object_mass":
                    # uncommented at its documented default: the same trial as without it
                    on = edit(full_text, table, key, f"{key.name} = {toml_value(key.default)}")
                    cfg = load_config(write(folder, on, "uncommented.toml"))
                    assert dict(cfg.trial_settings())[key.name] == key.default, key.name
                    assert effective_trial_settings(cfg) == effective_trial_settings(full)
                    checked += 1
                continue  # not in the complete example's loaded values
            cfg = load_config(write(folder, edit(full_text, table, key, None), "left_out.toml"))
            if table.name == "trial":
                assert key.name not in cfg.trial_settings()
                assert getattr(effective_trial_settings(cfg), key.name) == key.default, key.name
                assert effective_trial_settings(cfg) == effective_trial_settings(full)
            else:
                assert getattr(cfg, key.attribute) == as_loaded(key.default), key.name
                assert same_config(cfg, full), key.name
            checked += 1
    # + n_candidates, seed, collision_free, [evaluation] gripper and missing
    assert checked == len(TABLES["trial"].keys) - 1 + 5


def test_a_trial_key_written_at_its_default_changes_the_config_hash(folder: Path) -> None:
    """As the ``[trial]`` section says: leave out what you do not change."""
    assert "leave out what you do not change" in TABLES["trial"].meaning
    minimal = load_config(write(folder, MINIMAL_EXAMPLE, "minimal.toml"))
    pinned = MINIMAL_EXAMPLE + f"\n[trial]\nhold_time_s = {TrialSettings().hold_time_s!r}\n"
    cfg = load_config(write(folder, pinned, "pinned.toml"))
    assert effective_trial_settings(cfg) == effective_trial_settings(minimal)
    assert config_hash(cfg) != config_hash(minimal)


def test_the_docs_page_is_the_rendered_reference(capsys) -> None:
    page = render_markdown()
    assert DOCS_PAGE.read_text(encoding="utf-8") == page, (
        "docs/config.md is out of date: graspbench config --reference > docs/config.md"
    )
    assert main(["config", "--reference"]) == 0
    assert capsys.readouterr().out == page
    assert "(not documented)" not in page
    for table in reference():
        for key in table.keys:
            assert f"| `{key.name}` |" in page, key.name

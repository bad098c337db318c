"""StoreSettings: the store's settings JSON written once, read back typed, a re-run's trial."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from graspbench_core.config import config_hash, load_config
from graspbench_core.object_masses import resolve_object_mass_kg
from graspbench_core.store import ResultsStore
from graspbench_core.store_settings import StoreSettings
from graspbench_core.trial_settings import TrialSettings

from .conftest import experiment_toml


def _config(tmp_path: Path, extra: str = ""):
    return load_config(
        experiment_toml(
            tmp_path / "exp.toml",
            store=tmp_path / "store",
            n_candidates=7,
            seed=5,
            sampling_extra="collision_free = true",
            extra=extra,
        )
    )


def test_the_json_round_trips_and_is_what_the_config_hash_covers(tmp_path: Path) -> None:
    cfg = _config(tmp_path, '[trial]\nsolver_iterations = 60\nobject_mass = "ycb"\n')
    settings = cfg.store_settings()
    assert settings.n_candidates == 7 and settings.seed == 5 and settings.collision_free
    assert settings.trial == {"solver_iterations": 60, "object_mass": "ycb"}
    data = json.loads(json.dumps(settings.to_json()))
    assert StoreSettings.from_json(data) == settings
    assert cfg.results_changing_settings() == data
    # a store opened by the config holds them, read back typed
    store = ResultsStore.open(cfg.store, config_hash=config_hash(cfg), settings=settings)
    assert store.settings == settings
    again = ResultsStore.open(cfg.store, read_only=True)
    assert again.settings == settings
    assert json.loads((cfg.store / "store.json").read_text())["settings"] == {
        config_hash(cfg): data
    }


def test_a_re_run_gets_the_stored_trial_per_object(tmp_path: Path) -> None:
    cfg = _config(tmp_path, '[trial]\nsolver_iterations = 60\nobject_mass = "ycb"\n')
    settings = cfg.store_settings()
    trial = settings.trial_settings(2)
    assert isinstance(trial, TrialSettings)
    assert trial.solver_iterations == 60
    assert trial.object_mass_kg == pytest.approx(resolve_object_mass_kg("ycb", 2))
    # the runner's task overrides give the same trial
    task_trial = TrialSettings(**dict(cfg.task_trial_overrides(2)))
    assert task_trial == trial
    assert settings.trial_settings(2, early_lift_end=False).early_lift_end is False
    # without an object the mass is left to the default
    assert settings.trial_settings().object_mass_kg == TrialSettings().object_mass_kg


def test_differences_name_each_setting(tmp_path: Path) -> None:
    a = StoreSettings(n_candidates=10, seed=0, trial={"solver_iterations": 60})
    b = StoreSettings(n_candidates=20, seed=0, trial={})
    assert a.differences(b, mine="store", theirs="exp.toml") == [
        "[sampling] n_candidates: store 10, exp.toml 20",
        "[trial] solver_iterations: store 60, exp.toml '(default)'",
    ]
    assert a.differences(a) == []


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"trial": {}}, "settings.sampling"),
        ({"sampling": {"n_candidates": "12", "seed": 0}}, "settings.sampling.n_candidates"),
        ({"sampling": {"n_candidates": 12, "seed": 1.5}}, "settings.sampling.seed"),
        (
            {"sampling": {"n_candidates": 12, "seed": 0, "collision_free": "no"}},
            "settings.sampling.collision_free",
        ),
        ({"sampling": {"n_candidates": 12, "seed": 0}, "trial": [1]}, "settings.trial"),
    ],
)
def test_malformed_settings_name_the_file_and_field(data: dict, field: str) -> None:
    with pytest.raises(ValueError, match=rf"somewhere/store\.json: {field}: expected"):
        StoreSettings.from_json(data, where="somewhere/store.json")


def test_settings_written_before_collision_free_existed_read_as_false() -> None:
    old = {"hash_version": 2, "sampling": {"n_candidates": 12, "seed": 3}, "trial": {}}
    assert StoreSettings.from_json(old).collision_free is False

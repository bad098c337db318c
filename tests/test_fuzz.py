"""Fuzzing every reader a user can feed: byte edits and truncations of real
files give either a result or one of the project's clean errors naming the file, never a
traceback, and no reader leaves a file behind."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from .fuzz_targets import CLEAN_ERRORS, TARGETS, FuzzTarget, mutate, names_the_file

EXAMPLES = {"model.ply": 12, "model.urdf": 12, "experiment.toml": 25}
"""Examples per target (slower readers get fewer); the others get ``DEFAULT_EXAMPLES``."""
DEFAULT_EXAMPLES = 30

edits = st.lists(
    st.tuples(st.integers(min_value=0, max_value=2**20), st.integers(0, 255)),
    min_size=1,
    max_size=4,
)
truncation = st.one_of(st.none(), st.integers(min_value=0, max_value=2**20))


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@pytest.mark.parametrize("target", TARGETS, ids=[t.name for t in TARGETS])
def test_reader_survives_byte_edits(target: FuzzTarget, scratch: Path) -> None:
    folder = scratch / target.name.replace(".", "_")
    folder.mkdir(exist_ok=True)
    path = target.seed(folder)
    original = path.read_bytes()
    target.read(path)  # the seed itself is valid

    @settings(
        max_examples=EXAMPLES.get(target.name, DEFAULT_EXAMPLES),
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(edits=edits, truncate_at=truncation)
    def check(edits, truncate_at) -> None:
        path.write_bytes(mutate(original, edits, truncate_at))
        before = sorted(p.relative_to(folder) for p in folder.rglob("*"))
        try:
            target.read(path)
        except CLEAN_ERRORS as exc:
            assert names_the_file(exc, path), f"{type(exc).__name__}: {exc}"
        after = sorted(p.relative_to(folder) for p in folder.rglob("*"))
        assert after == before, "a reader wrote or removed a file"

    check()

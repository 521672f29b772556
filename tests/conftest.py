"""Shared fixtures: the built-in FMUs, built from source once per test session."""

from __future__ import annotations

import os
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import settings

from usvcosim.fmus.build import ensure_built
from usvcosim.fmus.models import MODELS

# CI must not depend on luck: property tests draw the same examples every run. `HYPOTHESIS_PROFILE=explore`
# draws fresh random examples (and more of them) to hunt for new counter-examples locally.
settings.register_profile("deterministic", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))


@pytest.fixture(scope="session")
def fmu_paths() -> dict[tuple[str, int], str]:
    """{(built-in name, FMI version): path} for every built-in plant FMU."""
    return {(name, v): str(ensure_built(name, v)) for name in MODELS for v in (2, 3)}


@pytest.fixture(scope="session")
def base_fmu(fmu_paths) -> str:
    return fmu_paths[("odin-frigg-3dof", 2)]


@pytest.fixture(scope="session")
def current_fmu(fmu_paths) -> str:
    return fmu_paths[("odin-frigg-3dof-current", 2)]


def rewrite_model_description(src: str, dst: Path, edit: Callable[[str], str]) -> Path:
    """A copy of an FMU whose modelDescription.xml went through `edit` (to make broken FMUs)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dst

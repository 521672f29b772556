"""Shared fixtures: the built-in FMUs, built from source once per test session."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import settings

from usvcosim.contracts.plant import ACTUATOR_INPUTS, OUTPUTS
from usvcosim.fmus.build import ensure_built
from usvcosim.fmus.instance import FmuInstance, UnzippedFmu, open_instance
from usvcosim.fmus.models import MODELS

# CI must not depend on luck: property tests draw the same examples every run, and no example fails for being
# slow (hypothesis' per-example deadline is a timing threshold: a loaded machine failed it). Speed is measured
# in benchmarks/. `HYPOTHESIS_PROFILE=explore` draws fresh random examples (and more of them) to hunt for new
# counter-examples locally.
settings.register_profile("deterministic", derandomize=True, database=None, deadline=None)
settings.register_profile("explore", derandomize=False, max_examples=500, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))


# The fault suites repeat one scenario per service; CI runs a subset that still covers each path (a
# barrier member alone and sharing a process, the observer), `--all` the rest (marked `slow`). So do
# the benchmarks' smoke runs: those that start a distributed run, but one, are `slow`.
def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--all", action="store_true", help="also run the tests marked slow (the fault suites' "
                     "other repeats, the benchmarks' distributed runs)")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: another repeat of a fault suite or a benchmark's run, run with --all")


#: How the tests go to parallel workers (`pytest -n`, pytest-xdist's loadgroup): a system or reliability test
#: file on one worker (its module fixtures - the encounter batches, the campaigns - run once), and files that
#: share a machine-wide thing together: the network namespaces of one machine (the netns tests check that
#: every one of theirs is gone) and the in-process runs that the golden hashes and the thesis suite both read.
#: Unit tests go wherever a worker is free.
#: Files whose tests run one after the other on one worker. The realtime runs across namespaces (their
#: loops and routers under SCHED_FIFO, the CPUs polling) beside the live view's realtime run made its
#: observer lag a tick: they share a group, so they never overlap.
XDIST_GROUPS = {"test_netns.py": "netns", "test_router.py": "netns", "test_live.py": "netns",
                "test_golden.py": "thesis-runs", "test_colav_suite.py": "thesis-runs"}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.parent.name in ("system", "reliability"):
            item.add_marker(pytest.mark.xdist_group(XDIST_GROUPS.get(item.path.name, item.path.name)))
    if config.getoption("--all"):
        return
    skip = pytest.mark.skip(reason="slow: a fault suite's repeat or a benchmark's run (python -m pytest --all runs it)")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


def some_slow(values: list, fast: list) -> list:
    """Parametrize values: those in `fast` always run, the others are marked slow (run with --all)."""
    return [v if v in fast else pytest.param(*(v if isinstance(v, tuple) else (v,)), marks=pytest.mark.slow)
            for v in values]


@pytest.fixture(scope="session")
def fmu_paths() -> dict[tuple[str, int], str]:
    """{(built-in name, FMI version): path} for every built-in FMU (the whole vessels and the hull and jets
    of the two-FMU plant), FMI 2.0 and 3.0."""
    return {(name, v): str(ensure_built(name, v)) for name in MODELS for v in (2, 3)}


class InterfacePlant:
    """A built-in plant FMU by the interface's own names, for the physics tests: `step(throttle, nozzle, h)`."""

    def __init__(self, instance: FmuInstance):
        self.instance = instance

    def step(self, throttle: float, nozzle: float, h: float) -> None:
        self.instance.inputs[0], self.instance.inputs[1] = throttle, nozzle
        self.instance.step(h)

    def output_dict(self) -> dict[str, float]:
        return self.instance.output_dict()

    def close(self) -> None:
        self.instance.close()


def open_plant(fmu: UnzippedFmu, name: str, start_values: dict[str, float]) -> InterfacePlant:
    """An instance of a whole-vessel plant FMU with its interface inputs and every output it offers."""
    extra = [v.name for v in fmu.description.variables.values()
             if v.causality == "output" and v.type in ("Real", "Float64") and v.name not in OUTPUTS]
    outputs = [*OUTPUTS, *extra]
    return InterfacePlant(open_instance(fmu, name, start_values, ACTUATOR_INPUTS, outputs))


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


@pytest.fixture(scope="session")
def in_process_run(tmp_path_factory) -> Callable[[str], Path]:
    """`usvcosim run scenarios/NAME --in-process --no-plots`, once per scenario a session, its folder: the
    golden hashes (test_golden) and the thesis suite's checks (test_colav_suite) read the same run."""
    root = Path(__file__).resolve().parents[1]
    done: dict[str, Path] = {}

    def run(name: str) -> Path:
        if name not in done:
            out = tmp_path_factory.mktemp(name.replace("/", "-").removesuffix(".toml"))
            proc = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(root / "scenarios" / name), "--out",
                                   str(out), "--quiet", "--no-plots", "--in-process"], capture_output=True, text=True,
                                  timeout=300, cwd=root)
            assert proc.returncode == 0, proc.stderr
            done[name] = out
        return done[name]

    return run

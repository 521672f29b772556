"""Any vessel as the plant, run by the command: a plant of two FMUs (the built-in SSP) that converges to the
one-FMU plant at first order in its substeps and runs distributed and in-process to the same bytes; an FMU
with other names and units that, mapped, runs as the built-in does; a plant with its own low-level control
that tracks the guidance's references as its equations say (an independent integration of them); each vessel
its own plant; and the plant's mistakes refused before anything starts."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import tomli_w
from commands import nothing_started, refused, usvcosim
from plant_models import KINEMATIC, KINEMATIC_VARIABLES, RENAMED, RENAMED_VARIABLES, edited_ssp, kinematic_reference

from usvcosim.fmus.build import build_fmu, ensure_built

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenarios" / "default.toml"
FORMATION = ROOT / "scenarios" / "formation-route.toml"


def run(out: Path, *args: str, scenario: Path = DEFAULT, in_process: bool = True) -> dict:
    p = usvcosim("run", str(scenario), "--out", str(out), "--no-plots", "--quiet",
                 *(("--in-process",) if in_process else ()), *args, timeout=600)
    assert p.returncode == 0, p.stderr
    return json.loads((out / "summary.json").read_text())


def rows(out: Path) -> list[dict[str, str]]:
    with open(out / "timeseries.csv") as f:
        return list(csv.DictReader(f))


def final_error(a: Path, b: Path) -> float:
    """The larger of the two vessels' final position differences."""
    ra, rb = rows(a)[-1], rows(b)[-1]
    return max(math.hypot(float(ra[f"{v}_north_m"]) - float(rb[f"{v}_north_m"]),
                          float(ra[f"{v}_east_m"]) - float(rb[f"{v}_east_m"])) for v in ("odin", "frigg"))


def scenario_with(base: Path, path: Path, plant: dict | None = None, vessels: dict[int, dict] | None = None) -> Path:
    """`base` with its [plant] replaced by `plant` and vessels[i].plant given by `vessels`, written to `path`."""
    doc = tomllib.loads(base.read_text())
    if plant is not None:
        doc["plant"] = plant
    for i, own in (vessels or {}).items():
        doc["vessels"][i]["plant"] = own
    path.write_text(tomli_w.dumps(doc))
    return path


@pytest.fixture(scope="module")
def user_plants(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("user-plants")
    return {m.name: build_fmu(m, 2, out) for m in (RENAMED, KINEMATIC)}


SSP = ("--set", 'plant.fmu="odin-frigg-hull-jets"')
SHORT = ("--set", "simulation.duration_s=300")


def test_the_two_fmu_plant_converges_to_the_one_fmu_plant_at_first_order(tmp_path):
    """The default scenario, closed loop: the two-FMU plant's final positions against the one-FMU plant's. The
    Jacobi master's lag of one substep makes the difference first order in h / substeps: it halves as the
    substeps double (1 ms internal steps, so the model's own step lag is under 8 % of the smallest substep: each
    ratio is 2 within 20 %). At the default settings (one substep, 10 ms internal steps) a plant swap must not
    move a vessel by more than 0.5 m in the scenario's 300 s (a twentieth of a hull; the formation's tolerances
    are metres), and the first-order model bounds it by twice the two-substep difference plus the step lag."""
    fine = ("--set", "plant.parameters.internal_step=0.001")
    runs = {"one": (*SHORT, *fine), "one-default": SHORT, "two-default": (*SHORT, *SSP),
            **{f"two{n}": (*SHORT, *SSP, *fine, "--set", f"plant.substeps={n}") for n in (1, 2, 4, 8)}}
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:  # independent runs, a process each
        list(pool.map(lambda item: run(tmp_path / item[0], *item[1]), runs.items()))
    errors = [final_error(tmp_path / "one", tmp_path / f"two{n}") for n in (1, 2, 4, 8)]
    ratios = [a / b for a, b in zip(errors, errors[1:], strict=False)]
    assert all(1.6 <= r <= 2.4 for r in ratios), (errors, ratios)
    assert final_error(tmp_path / "one-default", tmp_path / "two-default") <= 0.5


def test_an_ssp_plant_runs_distributed_and_in_process_to_the_same_bytes(tmp_path):
    a = run(tmp_path / "in", *SHORT, *SSP)
    b = run(tmp_path / "dist", *SHORT, *SSP, in_process=False)
    assert (tmp_path / "in" / "timeseries.csv").read_bytes() == (tmp_path / "dist" / "timeseries.csv").read_bytes()
    for s in (a, b):
        assert s["completed"] and s["plants"]["frigg"]["kind"] == "ssp"
        assert s["plants"]["odin"]["components"] == ["hull", "jets"] and s["plant"]["fmi_version"] == "2.0"


def test_an_fmu_with_other_names_and_units_runs_the_default_scenario_as_the_built_in_does(tmp_path, user_plants):
    """The thesis's vessel in degrees, knots and percent under other names: mapped (the conversions from its
    declared units), it steps the same equations, so every number of the run is the built-in run's (to the
    rounding of the conversions)."""
    shutil.copy(user_plants["renamed-vessel"], tmp_path / "mine.fmu")
    mine = scenario_with(DEFAULT, tmp_path / "mine.toml", {"fmu": "mine.fmu", "variables": RENAMED_VARIABLES})
    run(tmp_path / "builtin", *SHORT)
    s = run(tmp_path / "mine", *SHORT, scenario=mine)
    assert s["plant"]["model_name"] == "renamed-vessel"
    worst = 0.0
    for ra, rb in zip(rows(tmp_path / "builtin"), rows(tmp_path / "mine"), strict=True):
        for k, va in ra.items():
            if va and rb[k]:
                worst = max(worst, abs(float(va) - float(rb[k])) / (1.0 + abs(float(va))))
            else:
                assert va == rb[k], k
    assert worst <= 1e-9


def test_a_plant_with_its_own_low_level_control_tracks_the_guidance_references(tmp_path, user_plants):
    """plant.interface = reference: the thesis's autopilot is not run; the controller sends the guidance's speed
    and heading, the plant's own control tracks them. Oracle: its equations integrated in Python from the
    recorded references reproduce every recorded state; and the formation still sails its route."""
    shutil.copy(user_plants["kinematic-vessel"], tmp_path / "kin.fmu")
    kin = scenario_with(FORMATION, tmp_path / "kin.toml", {"fmu": "kin.fmu", "interface": "reference",
                                                          "variables": KINEMATIC_VARIABLES})
    s = run(tmp_path / "out", scenario=kin)
    assert s["completed"] and s["plant"]["interface"] == "reference"
    assert s["path"]["waypoints_reached"] >= 2, s["path"]
    data = rows(tmp_path / "out")
    for v in ("odin", "frigg"):
        assert all(r[f"{v}_throttle"] == "" for r in data)  # no jets' demands: the plant's own control
        refs = [(float(r[f"{v}_surge_setpoint_mps"]), float(r[f"{v}_heading_setpoint_rad"])) for r in data[:-1]]
        r0 = data[0]
        start = tuple(float(r0[f"{v}_{f}"]) for f in ("north_m", "east_m", "heading_rad", "surge_mps",
                                                        "yaw_rate_rps"))
        expected = kinematic_reference(refs, start)
        for r, (x, y, psi, u, yaw) in zip(data[1:], expected, strict=True):
            got = [float(r[f"{v}_{f}"]) for f in ("north_m", "east_m", "heading_rad", "surge_mps", "yaw_rate_rps")]
            want = [x, y, math.remainder(psi, 2 * math.pi), u, yaw]
            assert got == pytest.approx(want, rel=1e-9, abs=1e-9), (v, r["t_s"])


def test_each_vessel_may_have_its_own_plant(tmp_path, user_plants):
    """Odin the two-FMU SSP, Frigg the renamed FMU with its mapping, distributed: one run, each vessel's plant
    its own and named in the summary."""
    shutil.copy(user_plants["renamed-vessel"], tmp_path / "mine.fmu")
    mixed = scenario_with(DEFAULT, tmp_path / "mixed.toml", vessels={
        0: {"fmu": "odin-frigg-hull-jets"}, 1: {"fmu": "mine.fmu", "variables": RENAMED_VARIABLES}})
    s = run(tmp_path / "out", *SHORT, scenario=mixed, in_process=False)
    assert s["completed"]
    assert s["plants"]["odin"]["kind"] == "ssp" and s["plants"]["frigg"]["model_name"] == "renamed-vessel"


def test_the_plants_mistakes_are_refused_before_anything_starts(tmp_path):
    ssp = ensure_built("odin-frigg-hull-jets", 2)
    broken = edited_ssp(ssp, tmp_path / "broken.ssp", ssd=lambda s: s.replace(
        'startConnector="tau_v" endElement="hull"', 'startConnector="tau_w" endElement="hull"'))
    cases = [
        (("--set", 'plant.variables.heading="psi"'), "plant.variables.heading: no variable 'psi' (output, Real, rad"),
        (("--set", 'plant.interface="reference"'), "plant.variables.surge_ref: no variable 'surge_ref'"),
        (("--set", f'plant.fmu="{broken}"'), "SystemStructure.ssd:"),
        (("--set", f'plant.fmu="{broken}"'), "connection: component 'jets' has no variable or connector 'tau_w'"),
        (("--set", 'vessels[1].plant.fmu="nowhere.fmu"'), "vessels[1].plant.fmu: no such file"),
        (("--set", 'plant.fmu="plant.txt"'), "or the path of an .fmu or an .ssp file"),
        (("--set", 'plant.variables.warp="x"'), "plant.variables: Value error, warp: not a signal of the plant "
                                                "interface"),
    ]
    for i, (args, named) in enumerate(cases):
        out = tmp_path / f"out{i}"
        refused(usvcosim("run", str(DEFAULT), "--out", str(out), *args, cwd=tmp_path), named)
        nothing_started(out)

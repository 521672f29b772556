"""The built FMUs are valid FMI 2.0 / 3.0 archives that carry their sources and meet the plant
interface; a broken FMU is rejected naming every bad variable."""

from __future__ import annotations

import multiprocessing
import re
import zipfile
from pathlib import Path

import pytest
from conftest import rewrite_model_description
from fmpy.validation import validate_fmu

from usvcosim.contracts.plant import PLANT_INTERFACE, PlantInterfaceError
from usvcosim.contracts.scenario import PlantModelSettings
from usvcosim.fmus.build import build_fmu, config_header
from usvcosim.fmus.models import BASE, MODELS
from usvcosim.fmus.plant import check_plant


def check_plant_fmu(path):
    return check_plant(str(path), PlantModelSettings())


def test_fmpy_validate_passes_for_every_built_fmu(fmu_paths):
    assert len(fmu_paths) == 2 * len(MODELS)
    for path in fmu_paths.values():
        assert validate_fmu(path) == [], path


def test_every_fmu_carries_its_sources_and_binary(fmu_paths):
    for (_name, version), path in fmu_paths.items():
        names = zipfile.ZipFile(path).namelist()
        assert "sources/model.c" in names and "sources/config.h" in names
        assert f"sources/fmi{version}_glue.c" in names
        assert any(n.startswith("binaries/") and n.endswith(".so") for n in names)
        if version == 3:
            assert "sources/buildDescription.xml" in names


def test_every_whole_vessel_fmu_meets_the_plant_interface(fmu_paths):
    for (name, version), path in fmu_paths.items():
        if MODELS[name].part != "whole":
            continue
        info = check_plant_fmu(path)
        assert info.fmi_version == f"{version}.0"
        assert set(info.optional_outputs) == {"rpm", "nozzle_angle", "thrust", "tau_u", "tau_v", "tau_r"}


def test_generated_table_matches_model_description():
    header = config_header(BASE)
    rows = re.findall(r'\{(\d+), offsetof\(ModelData, (\w+)\), \w+, "(\w+)", 0, 1.0, 0.0\}', header)
    assert [(int(vr), name) for vr, _, name in rows] == [
        (i + 1, v.name) for i, v in enumerate(BASE.variables)]


def test_broken_fmu_names_every_missing_or_wrong_variable(base_fmu, tmp_path):
    def edit(xml: str) -> str:
        xml = re.sub(r'<ScalarVariable name="yaw_rate".*?</ScalarVariable>', "", xml)
        return xml.replace('name="throttle" valueReference="1" causality="input"',
                           'name="throttle" valueReference="1" causality="output"')

    broken = rewrite_model_description(base_fmu, tmp_path / "broken.fmu", edit)
    with pytest.raises(PlantInterfaceError) as err:
        check_plant_fmu(broken)
    text = str(err.value)
    assert "plant.variables.yaw_rate: no variable 'yaw_rate' (output, Real, rad/s: Yaw rate r)" in text
    assert "plant.variables.throttle: 'throttle' is output, the interface needs input" in text
    assert len(err.value.problems) == 3 and "the plant's inputs are nozzle; its outputs" in err.value.problems[-1]


def test_missing_fmu_file_is_a_clear_error(tmp_path):
    with pytest.raises(PlantInterfaceError, match="no such file"):
        check_plant_fmu(tmp_path / "nope.fmu")


def test_rebuild_is_skipped_when_inputs_are_unchanged(tmp_path):
    first = build_fmu(BASE, 2, tmp_path)
    mtime = first.stat().st_mtime_ns
    assert build_fmu(BASE, 2, tmp_path).stat().st_mtime_ns == mtime
    assert build_fmu(BASE, 2, tmp_path, force=True).exists()


def test_interface_lists_the_required_names():
    names = {v.name for v in PLANT_INTERFACE}
    assert {"throttle", "nozzle", "north", "east", "heading", "surge", "sway", "yaw_rate",
            "north_0", "east_0", "heading_0", "surge_0", "sway_0", "yaw_rate_0"} == names


@pytest.mark.parametrize("version", [2, 3])
def test_the_sources_compile_without_a_warning(tmp_path, capsys, version):
    """-Wall -Wextra clean, and the build shows what the compiler says (it printed nothing here)."""
    build_fmu(BASE, version, tmp_path, force=True)
    assert "warning" not in capsys.readouterr().err


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_state_get_set_and_serialize_restore_the_run(fmu_paths, version):
    """The shared FMU-state code (fmu_common.c) behind both standards' get/set/serialize functions."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    path = fmu_paths[("odin-frigg-3dof", version)]
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cls = FMU2Slave if version == 2 else FMU3Slave
    slave = cls(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="x")
    slave.instantiate()
    if version == 2:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
    else:
        slave.enterInitializationMode(startTime=0.0)
    slave.exitInitializationMode()
    set_real = slave.setReal if version == 2 else slave.setFloat64
    get_real = slave.getReal if version == 2 else slave.getFloat64
    outputs = [vr["north"], vr["east"], vr["heading"], vr["surge"]]

    def run(t0: float, n: int) -> list[float]:
        for i in range(n):
            set_real([vr["throttle"], vr["nozzle"]], [0.7, 0.45 + 0.001 * i])
            slave.doStep(currentCommunicationPoint=t0 + 0.1 * i, communicationStepSize=0.1)
        return list(get_real(outputs))

    run(0.0, 50)
    state = slave.getFMUState() if version == 3 else slave.getFMUstate()
    blob = (slave.serializeFMUState(state) if version == 3 else slave.serializeFMUstate(state))
    first = run(5.0, 50)
    (slave.setFMUState if version == 3 else slave.setFMUstate)(state)
    assert run(5.0, 50) == first
    restored = (slave.deserializeFMUState(blob) if version == 3 else slave.deSerializeFMUstate(blob))
    (slave.setFMUState if version == 3 else slave.setFMUstate)(restored)
    assert run(5.0, 50) == first and first[3] > 0.5
    slave.terminate()
    slave.freeInstance()


def _build_into(build_dir: str) -> str:
    return str(build_fmu(BASE, 2, build_dir=Path(build_dir), force=True))


def test_a_build_does_not_share_its_partial_file_with_another_builder(tmp_path):
    """Two runs started together on a fresh checkout each build the FMU. Each must write its own partial
    file and replace the target atomically: with one shared '.part' name the slower builder failed
    ('No such file or directory') when the first had renamed the file under it. Another builder's
    partial file, in the middle of being written, is here a directory that cannot be opened."""
    target = build_fmu(BASE, 2, build_dir=tmp_path)
    (tmp_path / (target.name + ".part")).mkdir()  # the shared name of the old code, busy
    assert build_fmu(BASE, 2, build_dir=tmp_path, force=True) == target
    with zipfile.ZipFile(target) as z:
        assert z.testzip() is None and "modelDescription.xml" in z.namelist()


def test_processes_building_the_same_fmu_at_once_all_get_a_whole_file(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(4) as pool:
        paths = pool.map(_build_into, [str(tmp_path)] * 4)
    assert len(set(paths)) == 1
    with zipfile.ZipFile(paths[0]) as z:
        assert z.testzip() is None and "modelDescription.xml" in z.namelist()
    assert not list(tmp_path.glob("*.fmu.[0-9]*.part"))

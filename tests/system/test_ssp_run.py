"""`usvcosim ssp run`: an SSP stepped open-loop by the plant's master, every component output recorded - checked
against an independent master, OSP's libcosim (libcosimpy's CosimExecution.from_ssp_file with its fixed-step
algorithm), on an SSP this project did not shape for its own master: parameter sets from .ssv files, a linear
transformation on a connection, FMI 1.0 and 2.0 components mixed."""

from __future__ import annotations

import csv
import json
import zipfile
from pathlib import Path

import pytest
from commands import refused, usvcosim

from usvcosim.fmus.build import build_fmu, ensure_built
from usvcosim.fmus.models import JETS

SSD = '''<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:osp="https://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="open-loop">
  <ssd:System name="open-loop">
    <ssd:Elements>
      <ssd:Component name="hull" source="resources/hull.fmu">
        <ssd:Connectors>
          <ssd:Connector name="tau_u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="tau_v" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="tau_r" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="surge" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding source="resources/hull.ssv"/></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="jets" source="resources/jets.fmu">
        <ssd:Connectors>
          <ssd:Connector name="surge" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="tau_u" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="tau_v" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="tau_r" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding source="resources/jets.ssv"/></ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="jets" startConnector="tau_u" endElement="hull" endConnector="tau_u">
        <ssc:LinearTransformation factor="0.9" offset="50"/>
      </ssd:Connection>
      <ssd:Connection startElement="jets" startConnector="tau_v" endElement="hull" endConnector="tau_v"/>
      <ssd:Connection startElement="jets" startConnector="tau_r" endElement="hull" endConnector="tau_r"/>
      <ssd:Connection startElement="hull" startConnector="surge" endElement="jets" endConnector="surge"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="60.0">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">
      <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.1"/></osp:Algorithm>
    </ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
'''


def ssv(name: str, values: dict[str, float]) -> str:
    body = "".join(f'<ssv:Parameter name="{k}"><ssv:Real value="{v}"/></ssv:Parameter>' for k, v in values.items())
    return ('<?xml version="1.0" encoding="UTF-8"?><ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/'
            f'SystemStructureParameterValues" version="1.0" name="{name}"><ssv:Parameters>{body}</ssv:Parameters>'
            "</ssv:ParameterSet>")


@pytest.fixture(scope="module", params=["fmi2", "fmi1+fmi2"])
def open_loop(request, tmp_path_factory) -> Path:
    """The hull and the jets open loop (full throttle, the nozzle off centre, from 3 m/s), their parameters from
    .ssv files, the surge force through a linear transformation; the jets FMI 1.0 in the mixed variant."""
    tmp = tmp_path_factory.mktemp("ssp")
    built = zipfile.ZipFile(ensure_built("odin-frigg-hull-jets", 2))
    jets = build_fmu(JETS, 1, tmp).read_bytes() if request.param == "fmi1+fmi2" else built.read("resources/jets.fmu")
    path = tmp / "open-loop.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", SSD)
        z.writestr("resources/hull.fmu", built.read("resources/hull.fmu"))
        z.writestr("resources/jets.fmu", jets)
        z.writestr("resources/hull.ssv", ssv("hull", {"surge_0": 3.0, "heading_0": 0.3}))
        z.writestr("resources/jets.ssv", ssv("jets", {"throttle": 0.8, "nozzle": 0.62, "rpm_0": 900.0}))
    return path


def test_ssp_run_records_every_component_output(open_loop, tmp_path):
    p = usvcosim("ssp", "run", str(open_loop), "--out", str(tmp_path / "out"))  # step and stop from the SSD
    assert p.returncode == 0, p.stderr
    with open(tmp_path / "out" / "timeseries.csv") as f:
        data = list(csv.DictReader(f))
    assert list(data[0])[:4] == ["t_s", "hull.north", "hull.east", "hull.heading"] and "jets.tau_u" in data[0]
    assert len(data) == 601 and data[-1]["t_s"] == "60.0"
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["completed"] and s["steps"] == 600 and s["step_s"] == 0.1 and s["columns"] == 13
    assert [c["name"] for c in s["components"]] == ["hull", "jets"]
    assert float(data[0]["hull.surge"]) == 3.0 and float(data[0]["jets.rpm"]) == 900.0  # the .ssv's values


def test_ssp_run_equals_libcosim_at_every_step(open_loop, tmp_path):
    """libcosim's fixed-step algorithm is Jacobi too (every slave steps, then the variables are transferred,
    functions - its linear transformations - included) and initialises by iterating the transfers as many
    times as there are simulators: the same master, so every output of every step equals ours to 1e-9.
    Step 0 is not compared: libcosim's last-value observer holds no sample before the first step."""
    from libcosimpy import CosimExecution as libcosim  # the test extra has it: an oracle must not skip
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    p = usvcosim("ssp", "run", str(open_loop), "--out", str(tmp_path / "out"))
    assert p.returncode == 0, p.stderr
    with open(tmp_path / "out" / "timeseries.csv") as f:
        ours = list(csv.DictReader(f))
    log_output_level(CosimLogLevel.ERROR)
    ex = libcosim.CosimExecution.from_ssp_file(str(open_loop))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {n: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for n, i in index.items()}
    columns = [c.split(".", 1) for c in ours[0] if c != "t_s"]
    worst = 0.0
    for row in ours[1:]:
        ex.step(1)
        for comp, var in columns:
            theirs = observer.last_real_values(index[comp], [refs[comp][var]])[0]
            worst = max(worst, abs(theirs - float(row[f"{comp}.{var}"])) / (1.0 + abs(theirs)))
    assert worst <= 1e-9


def test_ssp_run_refuses_what_it_cannot_run(open_loop, tmp_path):
    builtin = "odin-frigg-hull-jets"
    refused(usvcosim("ssp", "run", builtin, "--out", str(tmp_path / "a")), "give --step")
    refused(usvcosim("ssp", "run", str(ensure_built("odin-frigg-3dof", 2)), "--step", "0.1", "--out",
                     str(tmp_path / "b")), "not an SSP")
    refused(usvcosim("ssp", "run", str(open_loop), "--order", "hull", "--out", str(tmp_path / "c")),
            "--order orders a gauss-seidel master")
    refused(usvcosim("ssp", "run", str(open_loop), "--algorithm", "gauss-seidel", "--order", "rudder", "--out",
                     str(tmp_path / "d")), "--order: no component rudder (they are hull, jets)")
    refused(usvcosim("ssp", "run", str(tmp_path / "none.ssp"), "--out", str(tmp_path / "e")), "no such file")
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "x").write_text("")
    refused(usvcosim("ssp", "run", str(open_loop), "--out", str(tmp_path / "f")), "is not empty")
    for folder in "abcde":
        assert not (tmp_path / folder).exists()


def test_validate_fmu_says_which_level_a_plant_meets(tmp_path):
    p = usvcosim("validate-fmu", "odin-frigg-hull-jets")
    assert p.returncode == 0 and "meets the plant interface at the actuator level (an SSP of hull, jets" in p.stdout
    refused(usvcosim("validate-fmu", "odin-frigg-3dof", "--interface", "reference"),
            "plant.variables.surge_ref: no variable 'surge_ref'")
    refused(usvcosim("validate-fmu", str(ensure_built("odin-frigg-jets", 2))), "at either level",
            "as an actuator-level plant", "plant.variables.north: no variable 'north'")

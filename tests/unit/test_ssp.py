"""Plants of several FMUs from an SSP (fmus.ssp, fmus.system): the built-in system's SSD is valid SSP 1.0, the
reader flattens what the SSD says (connections, conversions, parameter bindings in their precedence, nested
systems), the master's Jacobi coupling error falls at first order with the substeps (oracle: the one-FMU
plant of the same equations), FMI 1.0, 2.0 and 3.0 components mix, and every mistake an SSP can hold is
named with its SSD line, component and variable before anything runs."""

from __future__ import annotations

import math
import re
import zipfile
from dataclasses import replace

import pytest
from conftest import rewrite_model_description
from plant_models import KN, edited_ssp

from usvcosim.contracts.plant import ACTUATOR_INPUTS, OUTPUTS
from usvcosim.fmus.build import build_fmu, build_system, ensure_built
from usvcosim.fmus.instance import FmuError, UnzippedFmu, open_instance
from usvcosim.fmus.models import HULL_JETS, JETS, MODELS
from usvcosim.fmus.ssd import SspError
from usvcosim.fmus.ssp import read_ssp
from usvcosim.fmus.system import System, UnzippedSsp

SSD = "SystemStructure.ssd"


@pytest.fixture(scope="module")
def ssp2() -> str:
    return str(ensure_built("odin-frigg-hull-jets", 2))


def drive(plant, n: int = 600) -> None:
    """Full throttle, a nozzle step at 30 s: a run that turns and speeds up."""
    for k in range(n):
        plant.inputs[0], plant.inputs[1] = 0.8, (0.62 if k < 300 else 0.4)
        plant.step(0.1)


def finals(paths, starts: dict[str, float], n: int, outputs=OUTPUTS) -> list[list[float]]:
    """Each SSP's outputs after `drive` for n steps, from `starts`."""
    out = []
    for path in paths:
        ssp = UnzippedSsp.open(str(path))
        plant = System(ssp, "x", starts, ACTUATOR_INPUTS, list(outputs))
        drive(plant, n)
        out.append(list(plant.outputs))
        plant.close()
        ssp.close()
    return out


def final_position_error(ssp: str, substeps: int, algorithm: str = "jacobi", order: tuple[str, ...] = (),
                         **starts: float) -> float:
    """The two-FMU plant against the one-FMU plant (the same equations integrated together), open loop."""
    one = UnzippedFmu.open(str(ensure_built("odin-frigg-3dof", 2)))
    two = UnzippedSsp.open(ssp)
    try:
        a = open_instance(one, "one", starts, ACTUATOR_INPUTS, OUTPUTS)
        b = System(two, "two", starts, ACTUATOR_INPUTS, OUTPUTS, substeps, algorithm, order)
        drive(a)
        drive(b)
        error = math.hypot(a.outputs[0] - b.outputs[0], a.outputs[1] - b.outputs[1])
        a.close()
        b.close()
        return error
    finally:
        one.close()
        two.close()


def test_the_built_in_systems_ssd_is_valid_ssp_1_0(ssp2):
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree

    root = etree.fromstring(zipfile.ZipFile(ssp2).read(SSD))
    validate_tree(root, "SystemStructureDescription.xsd")  # fmpy's copy of the standard's schema; raises


def test_the_reader_flattens_what_the_ssd_says(ssp2):
    flat = read_ssp(ssp2)
    assert flat.components == {"hull": "resources/hull.fmu", "jets": "resources/jets.fmu"}
    assert {(lk.source, lk.target) for lk in flat.links} == {
        (("jets", "tau_u"), ("hull", "tau_u")), (("jets", "tau_v"), ("hull", "tau_v")),
        (("jets", "tau_r"), ("hull", "tau_r")), (("hull", "surge"), ("jets", "surge"))}
    assert [(t.component, t.variable) for t in flat.signals["internal_step"].targets] == [
        ("hull", "internal_step"), ("jets", "internal_step")]
    assert flat.signals["north"].source.component == "hull" and flat.signals["rpm"].source.component == "jets"
    assert flat.fmi_versions == "2.0" and flat.notes == []


def test_the_jacobi_coupling_error_falls_at_first_order_with_the_substeps(ssp2):
    """Jacobi breaks the hull-jets loop with a lag of one substep (the jets' forces from the surge speed of
    the step before): a first-order error in h / substeps, so doubling the substeps halves it. The model's
    own internal step (1 ms here) adds a lag of its own that does not shrink: at 8 substeps (12.5 ms) it is
    8 % of the lag, so each ratio is 2 within 15 %."""
    errors = [final_position_error(ssp2, n, internal_step=0.001, surge_0=3.0) for n in (1, 2, 4, 8)]
    ratios = [a / b for a, b in zip(errors, errors[1:], strict=False)]
    assert all(1.7 <= r <= 2.3 for r in ratios), (errors, ratios)


def test_gauss_seidel_hull_first_removes_the_surge_lag(ssp2):
    """Hull, then jets: the jets step on the surge speed the hull reached in this step, so only the forces'
    hold over a step is left: closer to the one-FMU plant than Jacobi at the same substeps."""
    jacobi = final_position_error(ssp2, 2, internal_step=0.001, surge_0=3.0)
    seidel = final_position_error(ssp2, 2, "gauss-seidel", ("hull", "jets"), internal_step=0.001, surge_0=3.0)
    assert seidel < jacobi
    with pytest.raises(FmuError, match="order names no component rudder"):
        final_position_error(ssp2, 1, "gauss-seidel", ("rudder",))


def test_fmi_1_2_and_3_components_mix_and_give_the_same_bits(tmp_path, ssp2):
    """The same C model behind each standard's glue: an SSP with FMI 1.0 jets and an FMI 2.0 hull steps the
    same numbers as the all-FMI 2.0 one, and as the all-FMI 3.0 one."""
    jets1 = build_fmu(JETS, 1, tmp_path)
    mixed = edited_ssp(ssp2, tmp_path / "mixed.ssp", replace_member={"resources/jets.fmu": jets1.read_bytes()})
    assert read_ssp(mixed).fmi_versions == "1.0+2.0"
    ssp3 = str(ensure_built("odin-frigg-hull-jets", 3))
    a, b, c = finals((ssp2, mixed, ssp3), {"surge_0": 2.0}, 300)
    assert a == b == c


def test_a_connection_converts_between_the_units_its_connectors_declare(tmp_path, ssp2):
    """Jets that take the surge speed in knots (their FMU declares it so): the SSD's connection from the
    hull's m/s converts it (SSP: unit conversion before any transformation); every output equals the plain
    system's to rounding."""
    surge = next(v for v in JETS.variables if v.name == "surge")
    knots = replace(JETS, name="jets-kn", identifier="jets_kn", variables=tuple(
        replace(v, unit="kn", scale=KN) if v is surge else v for v in JETS.variables))
    system = replace(HULL_JETS, name="hull-jets-kn", components=(("hull", "odin-frigg-hull"), ("jets", "jets-kn")))
    path = build_system(system, 2, tmp_path, models={**MODELS, "jets-kn": knots})
    assert '<ssd:Connector name="surge" kind="input"><ssc:Real unit="kn"/>' in zipfile.ZipFile(path).read(SSD).decode()
    link = next(lk for lk in read_ssp(path).links if lk.target == ("jets", "surge"))
    assert link.factor == pytest.approx(KN, rel=1e-15)
    plain, knots = finals((ssp2, path), {"surge_0": 2.0}, 300)
    assert knots == pytest.approx(plain, rel=1e-12)


def _with_bindings(ssd: str) -> str:
    """The hull given surge_0 by two bindings of its own (the later wins) and by the system (which wins over
    both), the jets their demands through a prefixed, mapped parameter set at the system's level."""
    hull = '''<ssd:ParameterBindings>
          <ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="a"><ssv:Parameters>
            <ssv:Parameter name="surge_0"><ssv:Real value="1.0"/></ssv:Parameter>
            <ssv:Parameter name="heading_0"><ssv:Real value="0.5"/></ssv:Parameter>
            <ssv:Parameter name="no_such"><ssv:Real value="1.0"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>
          <ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="b"><ssv:Parameters>
            <ssv:Parameter name="surge_0"><ssv:Real value="2.0"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>'''
    system = '''<ssd:ParameterBindings>
      <ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="c"><ssv:Parameters>
        <ssv:Parameter name="hull.surge_0"><ssv:Real value="3.0"/></ssv:Parameter>
      </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>
      <ssd:ParameterBinding prefix="jets."><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="d">
        <ssv:Parameters><ssv:Parameter name="speed"><ssv:Real value="500"/></ssv:Parameter></ssv:Parameters>
        </ssv:ParameterSet></ssd:ParameterValues>
        <ssd:ParameterMapping><ssm:ParameterMapping version="1.0">
          <ssm:MappingEntry source="jets.speed" target="jets.rpm_0"><ssc:LinearTransformation factor="2" offset="100"/>
          </ssm:MappingEntry></ssm:ParameterMapping></ssd:ParameterMapping>
      </ssd:ParameterBinding>
    </ssd:ParameterBindings>
    <ssd:Elements>'''
    ssd = ssd.replace('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"',
                      'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
                      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
                      'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping"')
    ssd = ssd.replace("</ssd:Connectors>\n    <ssd:Elements>", "</ssd:Connectors>\n    " + system, 1)
    return re.sub(r"(<ssd:Component name=\"hull\".*?</ssd:Connectors>)\s*</ssd:Component>",
                  lambda m: m.group(1) + "\n        " + hull, ssd, count=1, flags=re.S)


def test_parameter_bindings_apply_in_the_ssps_order_of_precedence(tmp_path, ssp2):
    path = edited_ssp(ssp2, tmp_path / "bound.ssp", ssd=_with_bindings)
    flat = read_ssp(path)
    assert flat.start_values["hull"] == {"surge_0": 3.0, "heading_0": 0.5}  # the system's, over the later, over
    assert flat.start_values["jets"] == {"rpm_0": 1100.0}  # prefixed, mapped, transformed
    assert any("parameter 'no_such' matches no variable of hull (ignored)" in n for n in flat.notes)
    ssp = UnzippedSsp.open(str(path))
    plant = System(ssp, "x", {"heading_0": 1.0}, ACTUATOR_INPUTS, [*OUTPUTS, "jets.rpm"])  # the scenario's win
    assert plant.output_dict()["surge"] == 3.0 and plant.output_dict()["heading"] == pytest.approx(1.0)
    assert plant.output_dict()["jets.rpm"] == 1100.0
    plant.close()
    ssp.close()


def test_a_nested_system_is_flattened(tmp_path, ssp2):
    """The hull and jets inside a subsystem whose connectors relay the demands in and the motion out give the
    flat system's numbers."""
    def nest(ssd: str) -> str:
        elements = re.search(r"<ssd:Elements>(.*?)</ssd:Elements>", ssd, re.S).group(1)
        inner = re.search(r"<ssd:Connections>(.*?)</ssd:Connections>", ssd, re.S).group(1)
        inner = "\n".join(ln for ln in inner.splitlines() if "startElement" in ln and "endElement" in ln)
        sub = f'''<ssd:System name="boat"><ssd:Connectors>
            <ssd:Connector name="throttle" kind="input"><ssc:Real/></ssd:Connector>
            <ssd:Connector name="nozzle" kind="input"><ssc:Real/></ssd:Connector>
            <ssd:Connector name="north" kind="output"><ssc:Real/></ssd:Connector>
            <ssd:Connector name="east" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>
          <ssd:Elements>{elements}</ssd:Elements><ssd:Connections>{inner}
            <ssd:Connection startConnector="throttle" endElement="jets" endConnector="throttle"/>
            <ssd:Connection startConnector="nozzle" endElement="jets" endConnector="nozzle"/>
            <ssd:Connection startElement="hull" startConnector="north" endConnector="north"/>
            <ssd:Connection startElement="hull" startConnector="east" endConnector="east"/>
          </ssd:Connections></ssd:System>'''
        top = '''<ssd:Connectors><ssd:Connector name="throttle" kind="input"><ssc:Real/></ssd:Connector>
            <ssd:Connector name="nozzle" kind="input"><ssc:Real/></ssd:Connector>
            <ssd:Connector name="north" kind="output"><ssc:Real/></ssd:Connector>
            <ssd:Connector name="east" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>'''
        links = '''<ssd:Connections>
            <ssd:Connection startConnector="throttle" endElement="boat" endConnector="throttle"/>
            <ssd:Connection startConnector="nozzle" endElement="boat" endConnector="nozzle"/>
            <ssd:Connection startElement="boat" startConnector="north" endConnector="north"/>
            <ssd:Connection startElement="boat" startConnector="east" endConnector="east"/></ssd:Connections>'''
        head, rest = ssd.split("<ssd:Connectors>", 1)
        tail = rest.split("</ssd:System>", 1)[1]
        return f"{head}{top}<ssd:Elements>{sub}</ssd:Elements>{links}</ssd:System>{tail}"

    path = edited_ssp(ssp2, tmp_path / "nested.ssp", ssd=nest)
    flat = read_ssp(path)
    assert set(flat.components) == {"boat.hull", "boat.jets"}
    flat_system, nested = finals((ssp2, path), {}, 200, ("north", "east"))
    assert flat_system == nested


def _component_edit(ssd: str, component: str, old: str, new: str) -> str:
    start = ssd.index(f'<ssd:Component name="{component}"')
    end = ssd.index("</ssd:Component>", start)
    return ssd[:start] + ssd[start:end].replace(old, new, 1) + ssd[end:]


def _line(path, text: str) -> int:
    """The line of `text` in the SSD (`anchor|text`: the first after the anchor's line)."""
    ssd = zipfile.ZipFile(path).read(SSD).decode().splitlines()
    anchor, _, text = text.rpartition("|")
    start = next(i for i, ln in enumerate(ssd) if anchor in ln) if anchor else 0
    return next(i + 1 for i, ln in enumerate(ssd) if i >= start and text in ln)


def _swap(old: str, new: str):
    return lambda ssd: ssd.replace(old, new)


def _in_hull(old: str, new: str):
    return lambda ssd: _component_edit(ssd, "hull", old, new)


HULL = '<ssd:Component name="hull"|'
#: case: (how the SSP is broken, where (the marker of its SSD line), what the problem says)
BROKEN = {
    "missing resource": (dict(drop=("resources/jets.fmu",)), '<ssd:Component name="jets"',
                         "component 'jets': resources/jets.fmu is not in the archive"),
    "no such variable": (dict(ssd=_swap('startElement="jets" startConnector="tau_v"',
                                        'startElement="jets" startConnector="tau_w"')),
                         'startConnector="tau_w"', "connection: component 'jets' has no variable or connector 'tau_w'"),
    "type": (dict(ssd=_in_hull('<ssd:Connector name="tau_u" kind="input"><ssc:Real unit="N"/>',
                               '<ssd:Connector name="tau_u" kind="input"><ssc:Integer/>')),
             HULL + "<ssc:Integer/>",
             "component 'hull', variable 'tau_u': the connector is Integer, the FMU's variable is Real"),
    "causality": (dict(ssd=_in_hull('<ssd:Connector name="tau_v" kind="input">',
                                    '<ssd:Connector name="tau_v" kind="output">')),
                  HULL + '<ssd:Connector name="tau_v" kind="output">',
                  "component 'hull', variable 'tau_v': the connector is output, the FMU's variable is input"),
    "two into one": (dict(ssd=_swap('startConnector="tau_v" endElement="hull" endConnector="tau_v"',
                                    'startConnector="tau_v" endElement="hull" endConnector="tau_u"')),
                     'startConnector="tau_v" endElement="hull" endConnector="tau_u"',
                     "hull.tau_u has a connection already"),
    "output to output": (dict(ssd=_swap('startConnector="surge" endElement="jets" endConnector="surge"',
                                        'startConnector="surge" endElement="jets" endConnector="rpm"')),
                         'endConnector="rpm"', "connection hull.surge (output) - jets.rpm (output): no data can flow"),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_a_broken_ssp_is_refused_naming_the_line_the_component_and_the_variable(tmp_path, ssp2, case):
    edit, marker, expected = BROKEN[case]
    path = edited_ssp(ssp2, tmp_path / "broken.ssp", **edit)
    with pytest.raises(SspError) as err:
        read_ssp(path)
    line = _line(path, marker)
    assert any(p.startswith(f"{SSD}:{line}: ") and expected in p for p in err.value.problems), err.value.problems


def test_an_input_connected_to_nothing_without_a_start_value_is_refused(tmp_path, ssp2):
    jets = tmp_path / "jets.fmu"
    jets.write_bytes(zipfile.ZipFile(ssp2).read("resources/jets.fmu"))
    nostart = rewrite_model_description(str(jets), tmp_path / "nostart.fmu", lambda xml: re.sub(
        r'(<ScalarVariable name="surge" .*?<Real unit="m/s") start="0.0"', r"\1", xml, flags=re.S))
    unlinked = r'\s*<ssd:Connection startElement="hull" startConnector="surge"[^>]*/>'
    path = edited_ssp(ssp2, tmp_path / "open.ssp", replace_member={"resources/jets.fmu": nostart.read_bytes()},
                      ssd=lambda s: re.sub(unlinked, "", s))
    with pytest.raises(SspError) as err:
        read_ssp(path)
    line = _line(path, '<ssd:Component name="jets"')
    assert f"{SSD}:{line}: component 'jets': input 'surge' is connected to nothing and has no start value" in \
        err.value.problems


def test_a_component_built_for_another_platform_is_refused(tmp_path, ssp2):
    jets = zipfile.ZipFile(ssp2).read("resources/jets.fmu")
    src = tmp_path / "jets.fmu"
    src.write_bytes(jets)
    other = tmp_path / "other.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(other, "w") as zout:
        for item in zin.infolist():
            name = item.filename.replace("binaries/linux64/", "binaries/win64/").replace(".so", ".dll")
            zout.writestr(name, zin.read(item.filename))
    path = edited_ssp(ssp2, tmp_path / "win.ssp", replace_member={"resources/jets.fmu": other.read_bytes()})
    with pytest.raises(SspError, match=r"component 'jets' \(resources/jets.fmu\): no binary for this platform "
                       r"\(binaries/linux64/odin_frigg_jets.so; it has binaries/win64/odin_frigg_jets.dll\)"):
        read_ssp(path)


def test_not_an_ssp_is_refused(tmp_path):
    junk = tmp_path / "x.ssp"
    junk.write_text("not a zip")
    with pytest.raises(SspError, match="not an SSP"):
        read_ssp(junk)
    with zipfile.ZipFile(tmp_path / "y.ssp", "w") as z:
        z.writestr("readme.txt", "no SSD")
    with pytest.raises(SspError, match="SystemStructure.ssd is not in the archive"):
        read_ssp(tmp_path / "y.ssp")

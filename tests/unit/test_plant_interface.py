"""The plant interface as data (contracts.plant, fmus.plant): each signal bound to a plant's variable with the
conversion its declared units give, a mapping's mistakes named by key path, the two levels, a vessel's own
plant settings. Oracle for the conversions: the units' definitions (1 kn = 1852/3600 m/s, 1 deg = pi/180 rad)."""

from __future__ import annotations

import math

import pytest
from plant_models import KINEMATIC, KINEMATIC_VARIABLES, RENAMED, RENAMED_VARIABLES
from pydantic import ValidationError

from usvcosim.contracts.plant import PlantInterfaceError
from usvcosim.contracts.scenario import PlantModelSettings, Scenario
from usvcosim.fmus.build import build_fmu
from usvcosim.fmus.plant import bind, check_plant, offers, open_vessel_plant
from usvcosim.fmus.units import NAMED, ConversionError, conversion


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("plants")
    return {m.name: str(build_fmu(m, 2, out)) for m in (RENAMED, KINEMATIC)}


def test_unit_conversions_follow_the_units_definitions():
    assert conversion(NAMED["m/s"], NAMED["kn"]) == pytest.approx((3600.0 / 1852.0, 0.0), rel=1e-15)
    assert conversion(NAMED["rad"], NAMED["deg"]) == pytest.approx((180.0 / math.pi, 0.0), rel=1e-15)
    assert conversion(NAMED["1"], NAMED["%"]) == pytest.approx((100.0, 0.0))
    assert conversion(NAMED["rpm"], NAMED["1/s"]) == pytest.approx((1.0 / 60.0, 0.0))
    with pytest.raises(ConversionError, match="m/s is not a unit of rad"):
        conversion(NAMED["rad"], NAMED["m/s"])


def test_a_mapping_binds_each_signal_with_the_conversion_of_its_declared_unit(built):
    info = check_plant(built["renamed-vessel"], PlantModelSettings(variables=RENAMED_VARIABLES))
    b = dict(info.bindings)
    assert b["heading"].variable == "psi_deg" and b["heading"].scale == pytest.approx(180.0 / math.pi, rel=1e-15)
    assert b["surge"].scale == pytest.approx(3600.0 / 1852.0, rel=1e-15)
    assert b["throttle"].scale == pytest.approx(100.0) and b["nozzle"].identity  # nozzle_cmd declares no unit
    assert b["north_0"].variable == "x0" and b["heading_0"].scale == pytest.approx(180.0 / math.pi, rel=1e-15)
    assert set(info.optional_outputs) == {"rpm", "nozzle_angle", "thrust", "tau_u", "tau_v", "tau_r"}


def test_the_vessel_sees_the_bus_units_whatever_the_plant_computes_in(built):
    """Started at 10 knots, heading 90 degrees: the renamed FMU holds 10 kn and 90 deg, the bus reads SI."""
    file, plant = open_vessel_plant(built["renamed-vessel"], "x", PlantModelSettings(variables=RENAMED_VARIABLES),
                                    initial=(1.0, 2.0, math.pi / 2, 10 * 1852.0 / 3600.0, 0.0, 0.0))
    try:
        fmu_values = dict(zip(plant.sim.output_names, plant.sim.outputs, strict=True))
        assert fmu_values["psi_deg"] == pytest.approx(90.0) and fmu_values["u_kn"] == pytest.approx(10.0)
        north, east, heading, surge, _, _ = plant.state()
        assert (north, east) == (1.0, 2.0)
        assert heading == pytest.approx(math.pi / 2, rel=1e-15) and surge == pytest.approx(1852.0 / 360.0, rel=1e-15)
    finally:
        plant.close()
        file.close()


def test_an_unmapped_plant_is_refused_naming_every_signal_and_its_variables(built):
    with pytest.raises(PlantInterfaceError) as err:
        check_plant(built["renamed-vessel"], PlantModelSettings(), key="vessels[1].plant")
    problems = err.value.problems
    assert "vessels[1].plant.variables.heading: no variable 'heading' (output, Real, rad: Heading psi) (map it: " \
           'vessels[1].plant.variables.heading = "<variable>")' in problems
    assert len([p for p in problems if ": no variable " in p]) == 14  # every required signal
    assert any("the plant's inputs are nozzle_cmd, throttle_pct; its outputs" in p and "psi_deg" in p
               for p in problems)


@pytest.mark.parametrize(("signal", "mapping", "expected"), [
    ("heading", {"variable": "psi_deg", "scale": 1.0}, "'psi_deg' is in deg: scale and offset must be 57.2957795"),
    ("heading", {"variable": "u_kn"}, "'u_kn' is in kn: kn is not a unit of rad; give scale and offset"),
    ("heading", {"variable": "psi_deg", "unit": "rad"}, "'psi_deg' is declared in deg, not rad"),
    ("nozzle", {"variable": "nozzle_cmd", "unit": "furlong"}, "'furlong' is not a unit usvcosim knows"),
    ("throttle", {"variable": "x"}, "'x' is output, the interface needs input"),
    ("north_0", {"variable": "rpm"}, "'rpm' is output, the interface needs parameter"),
])
def test_a_wrong_mapping_is_named_by_its_key_path(built, signal, mapping, expected):
    settings = PlantModelSettings(variables={**RENAMED_VARIABLES, signal: mapping})
    with pytest.raises(PlantInterfaceError) as err:
        check_plant(built["renamed-vessel"], settings)
    assert any(p.startswith(f"plant.variables.{signal}") and expected in p for p in err.value.problems), \
        err.value.problems


def test_an_explicit_conversion_is_the_users_where_the_units_differ_in_kind(built):
    """A dimensionless demand onto a shaft speed, or an undeclared unit: the given scale and offset stand."""
    settings = PlantModelSettings(variables={**RENAMED_VARIABLES, "nozzle": {"variable": "nozzle_cmd",
                                                                            "scale": 2.0, "offset": -0.5}})
    available, _ = offers(built["renamed-vessel"])
    b, problems = bind(settings, available)
    assert problems == [] and (b["nozzle"].scale, b["nozzle"].offset) == (2.0, -0.5)


def test_the_reference_level_takes_a_speed_and_a_heading_or_yaw_rate_reference(built):
    info = check_plant(built["kinematic-vessel"], PlantModelSettings(interface="reference",
                                                                     variables=KINEMATIC_VARIABLES))
    b = dict(info.bindings)
    assert info.level == "reference" and {"surge_ref", "heading_ref"} <= set(b) and "yaw_rate_ref" not in b
    assert b["heading_ref"].scale == pytest.approx(180.0 / math.pi, rel=1e-15)
    without = {k: v for k, v in KINEMATIC_VARIABLES.items() if k != "heading_ref"}
    with pytest.raises(PlantInterfaceError, match="a reference-level plant takes heading_ref or yaw_rate_ref"):
        check_plant(built["kinematic-vessel"], PlantModelSettings(interface="reference", variables=without))
    with pytest.raises(PlantInterfaceError) as err:  # the same FMU as an actuator-level plant
        check_plant(built["kinematic-vessel"], PlantModelSettings(variables=KINEMATIC_VARIABLES))
    assert "plant.variables.surge_ref: not a signal of the actuator level (plant.interface = 'actuator')" in \
        err.value.problems


def test_a_signal_not_of_the_interface_is_refused_by_the_scenario():
    with pytest.raises(ValidationError, match="warp: not a signal of the plant interface; the signals are throttle"):
        PlantModelSettings(variables={"warp": "x"})
    with pytest.raises(ValidationError, match="scale must be finite and not 0"):
        PlantModelSettings(variables={"heading": {"variable": "psi", "scale": 0.0}})


def test_a_vessels_own_plant_replaces_the_keys_it_gives():
    sc = Scenario.model_validate({
        "plant": {"fmu": "a.fmu", "parameters": {"m": 3000.0}, "variables": {"heading": "psi"}, "substeps": 2},
        "vessels": [{"name": "odin"}, {"name": "frigg", "east_m": 40.0,
                                       "plant": {"fmu": "b.ssp", "variables": {"north": "x"}}}]})
    odin, frigg = sc.plant_of("odin"), sc.plant_of("frigg")
    assert odin.fmu == "a.fmu" and odin.variables["heading"].variable == "psi"
    assert frigg.fmu == "b.ssp" and set(frigg.variables) == {"north"}  # a table replaces the whole table
    assert frigg.parameters == {"m": 3000.0} and frigg.substeps == 2  # what it does not give is [plant]'s
    with pytest.raises(ValidationError, match="placement"):
        Scenario.model_validate({"vessels": [{"name": "odin", "plant": {"placement": "central"}}]})

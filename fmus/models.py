"""The built-in plant FMUs, described once: every variable's name, value reference, causality,
unit, start value and the C field that holds it.

`fmus.build` turns each `PlantModel` into the FMI 2.0 and FMI 3.0 modelDescription.xml and into a
generated `config.h` for the shared C glue, so the XML and the binary can never disagree.
Start values of the hull and jet parameters come from `contracts.vessel` (thesis Appendix A), the
same values the controller's model uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from usvcosim.contracts.plant import BUILTIN_PLANTS
from usvcosim.contracts.vessel import ODIN_FRIGG, VesselParameters


@dataclass(frozen=True)
class Variable:
    """One FMU variable (all Real/Float64). `c_field` names the member of `ModelData` in model.h. An FMU may
    declare a variable in other units than the model computes in: its value is `scale` x the model's +
    `offset` (the glue converts both ways). `depends_on`: the inputs an output depends on directly."""

    name: str
    causality: str  # parameter | input | output
    c_field: str
    description: str
    unit: str | None = None
    start: float | None = None
    variability: str = "continuous"  # parameters are "fixed"
    scale: float = 1.0
    offset: float = 0.0
    depends_on: tuple[str, ...] = ()


@dataclass(frozen=True)
class PlantModel:
    """An FMU built here from model.c: identifier (C symbol-safe), built-in name, variables, and which part
    of the vessel it is (model.h: the whole vessel, or its hull or its jets for a plant of two FMUs)."""

    name: str
    identifier: str
    description: str
    variables: tuple[Variable, ...] = field(default_factory=tuple)  # value reference = position + 1
    part: str = "whole"  # whole | hull | jets
    sources: str | None = None  # a folder with a model.c and model.h of its own (model.h's API), else ours


@dataclass(frozen=True)
class Connection:
    """One connection of a built-in system: an output of one component to an input of another."""

    start: tuple[str, str]  # (component, variable)
    end: tuple[str, str]


@dataclass(frozen=True)
class SystemModel:
    """A plant of several FMUs, built here as an SSP archive (fmus.build): its components (name -> model),
    the connections between them, and its own connectors - each bound to a component's variable - through
    which the plant interface reaches it (the inputs, the outputs and the parameters)."""

    name: str
    description: str
    components: tuple[tuple[str, str], ...]  # (component name, model name)
    connections: tuple[Connection, ...]
    connectors: tuple[tuple[str, str, str, str], ...]  # (name, kind, component, variable); a parameter may
    #                                                    bind several components' variables (one row each)


# Units used anywhere; each maps to SI base-unit exponents and a factor for the UnitDefinitions.
UNITS: dict[str, dict[str, float]] = {
    "m": {"m": 1},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "1": {},
    "rpm": {"s": -1, "factor": 1.0 / 60.0},
    "rpm/s": {"s": -2, "factor": 1.0 / 60.0},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/s": {"kg": 1, "s": -1},
    "kg/m": {"kg": 1, "m": -1},
    "kg.m/s": {"kg": 1, "m": 1, "s": -1},
    "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
    "kg.s/m2": {"kg": 1, "s": 1, "m": -2},
    "kg.s": {"kg": 1, "s": 1},
    "kg.m2.s": {"kg": 1, "m": 2, "s": 1},
    "N/(rpm)": {"kg": 1, "m": 1, "s": -1, "factor": 60.0},
    "N/(rpm2)": {"kg": 1, "m": 1, "factor": 3600.0},
    "1/kn": {"m": -1, "s": 1, "factor": 3600.0 / 1852.0},
    "1/kn2": {"m": -2, "s": 2, "factor": (3600.0 / 1852.0) ** 2},
    # for FMUs in other units (fmus.build builds any PlantModel)
    "%": {"factor": 0.01},
    "deg": {"rad": 1, "factor": math.pi / 180.0},
    "deg/s": {"rad": 1, "s": -1, "factor": math.pi / 180.0},
    "kn": {"m": 1, "s": -1, "factor": 1852.0 / 3600.0},
    "1/s": {"s": -1},
}


def _param(name: str, c_field: str, start: float, unit: str | None, description: str) -> Variable:
    return Variable(name, "parameter", c_field, description, unit, start, "fixed")


def _hull_and_jets(p: VesselParameters) -> list[Variable]:
    """Parameters of eqs. 3.3-3.19 with the Appendix A values as start values."""
    return _hull(p) + _jets(p) + [_internal_step()]


def _internal_step() -> Variable:
    return _param("internal_step", "internal_step", 0.01, "s",
                  "Fixed internal RK4 step (<= 0.01 s); doStep takes any communication step")


def _hull(p: VesselParameters) -> list[Variable]:
    """The hull's parameters, eqs. 3.3-3.9."""
    return [
        _param("m", "mass", p.mass_kg, "kg", "Rigid-body mass m (Appendix A)"),
        _param("I_z", "inertia_z", p.inertia_z_kgm2, "kg.m2", "Yaw moment of inertia I_z"),
        _param("X_u", "X_u", p.X_u, "kg/s", "Linear surge damping X_u"),
        _param("Y_v", "Y_v", p.Y_v, "kg/s", "Linear sway damping Y_v"),
        _param("Y_r", "Y_r", p.Y_r, "kg.m/s", "Linear sway-yaw damping Y_r"),
        _param("N_v", "N_v", p.N_v, "kg.m/s", "Linear yaw-sway damping N_v"),
        _param("N_r", "N_r", p.N_r, "kg.m2/s",
               "Linear yaw damping N_r (Appendix A prints 1281; Fossen sign convention: -1281)"),
        _param("X_uu", "X_uu", p.X_uu, "kg/m", "Quadratic surge damping X_{|u|u}"),
        _param("Y_vv", "Y_vv", p.Y_vv, "kg/m", "Quadratic sway damping Y_{|v|v}"),
        _param("N_rr", "N_rr", p.N_rr, "kg.m2", "Quadratic yaw damping N_{|r|r}"),
        _param("X_uuu", "X_uuu", p.X_uuu, "kg.s/m2", "Cubic surge damping X_{uuu}"),
        _param("Y_vvv", "Y_vvv", p.Y_vvv, "kg.s/m2", "Cubic sway damping Y_{vvv}"),
        _param("N_rrr", "N_rrr", p.N_rrr, "kg.m2.s", "Cubic yaw damping N_{rrr}"),
    ]


def _jets(p: VesselParameters) -> list[Variable]:
    """The linked water jets' parameters, eqs. 3.11-3.19."""
    return [
        _param("l_x", "l_x", p.lever_x_m, "m", "Jet lever arm along x (both jets), eq. 3.18"),
        _param("l_y", "l_y", p.lever_y_m, "m", "Jet lever arm |y| (starboard +, port -)"),
        _param("a0", "a0", p.a0, "1", "Thrust speed polynomial a0, eq. 3.13"),
        _param("a1", "a1", p.a1, "1/kn", "Thrust speed polynomial a1, eq. 3.13"),
        _param("a2", "a2", p.a2, "1/kn2", "Thrust speed polynomial a2, eq. 3.13"),
        _param("b0", "b0", p.b0, "N", "Thrust RPM polynomial b0, eq. 3.14"),
        _param("b1", "b1", p.b1, "N/(rpm)", "Thrust RPM polynomial b1, eq. 3.14"),
        _param("b2", "b2", p.b2, "N/(rpm2)", "Thrust RPM polynomial b2, eq. 3.14"),
        _param("rpm_min", "rpm_min", p.rpm_min, "rpm", "Minimum shaft speed, eq. 3.11"),
        _param("rpm_max", "rpm_max", p.rpm_max, "rpm", "Maximum shaft speed, eq. 3.11"),
        _param("rpm_rate", "rpm_rate", p.rpm_rate_per_s, "rpm/s", "Shaft speed rate limit, eq. 3.12"),
        _param("nozzle_max", "nozzle_max", p.nozzle_max_rad, "rad", "Nozzle angle limit, eq. 3.15"),
        _param("nozzle_rate", "nozzle_rate", p.nozzle_rate_rps, "rad/s",
               "Nozzle angle rate limit, eq. 3.16"),
    ]


def _initial_state() -> list[Variable]:
    return _initial_motion() + _initial_jets()


def _initial_motion() -> list[Variable]:
    return [
        _param("north_0", "north_0", 0.0, "m", "Initial north position x"),
        _param("east_0", "east_0", 0.0, "m", "Initial east position y"),
        _param("heading_0", "heading_0", 0.0, "rad", "Initial heading psi"),
        _param("surge_0", "surge_0", 0.0, "m/s", "Initial surge u (over ground, body frame)"),
        _param("sway_0", "sway_0", 0.0, "m/s", "Initial sway v (over ground, body frame)"),
        _param("yaw_rate_0", "yaw_rate_0", 0.0, "rad/s", "Initial yaw rate r"),
    ]


def _initial_jets() -> list[Variable]:
    return [
        _param("rpm_0", "rpm_0", ODIN_FRIGG.rpm_min, "rpm", "Initial shaft speed"),
        _param("nozzle_angle_0", "nozzle_angle_0", 0.0, "rad", "Initial nozzle angle"),
    ]


def _io() -> list[Variable]:
    return _demands() + _motion() + _jet_outputs()


def _demands() -> list[Variable]:
    return [
        Variable("throttle", "input", "throttle", "Throttle demand u_throttle in [0, 1] (eq. 3.11)",
                 "1", 0.0),
        Variable("nozzle", "input", "nozzle", "Nozzle demand u_nozzle in [0, 1], 0.5 centred "
                 "(eq. 3.15); > 0.5 gives a positive nozzle angle and a negative yaw moment", "1", 0.5),
    ]


def _motion() -> list[Variable]:
    return [
        Variable("north", "output", "north", "North position x (NED)", "m"),
        Variable("east", "output", "east", "East position y (NED)", "m"),
        Variable("heading", "output", "heading", "Heading psi, wrapped to (-pi, pi]", "rad"),
        Variable("surge", "output", "surge", "Surge speed u over ground (body frame)", "m/s"),
        Variable("sway", "output", "sway", "Sway speed v over ground (body frame)", "m/s"),
        Variable("yaw_rate", "output", "yaw_rate", "Yaw rate r", "rad/s"),
    ]


def _jet_outputs(depends_on: tuple[str, ...] = ()) -> list[Variable]:
    return [
        Variable("rpm", "output", "rpm", "Shaft speed omega after the rate limit (eq. 3.12)", "rpm"),
        Variable("nozzle_angle", "output", "delta", "Nozzle angle delta after the rate limit "
                 "(eq. 3.16)", "rad"),
        Variable("thrust", "output", "thrust", "Thrust T of one jet (eq. 3.13)", "N", depends_on=depends_on),
        Variable("tau_u", "output", "tau_u", "Surge force tau_u = 2T cos(delta) (eq. 3.17a)", "N",
                 depends_on=depends_on),
        Variable("tau_v", "output", "tau_v", "Sway force tau_v = 2T sin(delta) (eq. 3.17b)", "N",
                 depends_on=depends_on),
        Variable("tau_r", "output", "tau_r", "Yaw moment tau_r = l_x tau_v (eq. 3.18)", "N.m",
                 depends_on=depends_on),
    ]


def _forces_in() -> list[Variable]:
    return [
        Variable("tau_u", "input", "tau_u_in", "Surge force tau_u on the hull, held over a step (eq. 3.17a)",
                 "N", 0.0),
        Variable("tau_v", "input", "tau_v_in", "Sway force tau_v on the hull, held over a step (eq. 3.17b)",
                 "N", 0.0),
        Variable("tau_r", "input", "tau_r_in", "Yaw moment tau_r on the hull, held over a step (eq. 3.18)",
                 "N.m", 0.0),
    ]


def _current_and_added_mass() -> list[Variable]:
    return [
        _param("current_speed", "current_speed", 0.0, "m/s", "Ocean current speed V_c (NED, constant)"),
        _param("current_direction", "current_direction", 0.0, "rad",
               "Direction the current flows towards, beta_c (0 = north)"),
        _param("X_udot", "X_udot", 0.0, "kg", "Added mass X_{udot} (Fossen sign: <= 0)"),
        _param("Y_vdot", "Y_vdot", 0.0, "kg", "Added mass Y_{vdot} (Fossen sign: <= 0)"),
        _param("N_rdot", "N_rdot", 0.0, "kg.m2", "Added inertia N_{rdot} (Fossen sign: <= 0)"),
        Variable("surge_rel", "output", "u_r", "Surge speed relative to the water u_r", "m/s"),
        Variable("sway_rel", "output", "v_r", "Sway speed relative to the water v_r", "m/s"),
    ]


BASE = PlantModel(
    name="odin-frigg-3dof",
    identifier="odin_frigg_3dof",
    description="Odin/Frigg 10.5 m USV: Fossen 3-DOF hull with linked twin water jets "
    "(thesis ch. 3, Appendix A)",
    variables=tuple(_io() + _initial_state() + _hull_and_jets(ODIN_FRIGG)),
)

CURRENT = PlantModel(
    name="odin-frigg-3dof-current",
    identifier="odin_frigg_3dof_current",
    description="Odin/Frigg hull in a constant irrotational ocean current, damping on the "
    "water-relative velocity (Fossen 2011 ch. 10), optional added mass",
    variables=tuple(_io() + _initial_state() + _hull_and_jets(ODIN_FRIGG)
                    + _current_and_added_mass()),
)

HULL = PlantModel(
    name="odin-frigg-hull",
    identifier="odin_frigg_hull",
    description="Odin/Frigg hull alone: Fossen 3-DOF (thesis eqs. 3.3-3.9) under the jets' forces, held over "
    "each step; one of the two FMUs of odin-frigg-hull-jets",
    variables=tuple(_forces_in() + _motion() + _initial_motion() + _hull(ODIN_FRIGG) + [_internal_step()]),
    part="hull",
)

JETS = PlantModel(
    name="odin-frigg-jets",
    identifier="odin_frigg_jets",
    description="Odin/Frigg linked water jets alone (thesis eqs. 3.11-3.19): the demands and the surge speed "
    "through the water in, the forces on the hull out; one of the two FMUs of odin-frigg-hull-jets",
    variables=tuple(_demands() + [Variable("surge", "input", "surge_in", "Surge speed u_r through the water, "
                                            "held over a step (the thrust of eq. 3.13 depends on it)", "m/s", 0.0)]
                    + _jet_outputs(("surge",)) + _initial_jets() + _jets(ODIN_FRIGG) + [_internal_step()]),
    part="jets",
)

HULL_JETS = SystemModel(
    name="odin-frigg-hull-jets",
    description="Odin/Frigg as a plant of two FMUs, the hull and the water jets (the same model as "
    "odin-frigg-3dof, split), connected in an SSP: forces from the jets to the hull, the surge speed back",
    components=(("hull", HULL.name), ("jets", JETS.name)),
    connections=(Connection(("jets", "tau_u"), ("hull", "tau_u")), Connection(("jets", "tau_v"), ("hull", "tau_v")),
                 Connection(("jets", "tau_r"), ("hull", "tau_r")), Connection(("hull", "surge"), ("jets", "surge"))),
    connectors=(("throttle", "input", "jets", "throttle"), ("nozzle", "input", "jets", "nozzle"),
                *((v.name, "output", "hull", v.name) for v in _motion()),
                *((v.name, "output", "jets", v.name) for v in _jet_outputs()),
                *((v.name, "parameter", "hull", v.name) for v in _initial_motion()),
                *((v.name, "parameter", "jets", v.name) for v in _initial_jets()),
                ("internal_step", "parameter", "hull", "internal_step"),
                ("internal_step", "parameter", "jets", "internal_step")),
)

#: Every FMU built here: the whole vessels (plants by themselves) and the parts of the built-in systems.
MODELS: dict[str, PlantModel] = {m.name: m for m in (BASE, CURRENT, HULL, JETS)}
#: The plants of several FMUs built here as SSP archives.
SYSTEMS: dict[str, SystemModel] = {HULL_JETS.name: HULL_JETS}

# the table's own invariants, checked on import (an `assert` would vanish under python -O)
if unknown := sorted({v.unit for m in MODELS.values() for v in m.variables if v.unit is not None} - set(UNITS)):
    raise RuntimeError(f"fmus.models: variables with units not in UNITS: {', '.join(unknown)}")
if (*(m.name for m in MODELS.values() if m.part == "whole"), *SYSTEMS) != BUILTIN_PLANTS:
    raise RuntimeError("fmus.models: the whole models and the systems must be contracts.plant.BUILTIN_PLANTS")
for _system in SYSTEMS.values():
    _parts = {name: {v.name: v for v in MODELS[model].variables} for name, model in _system.components}
    for _c in _system.connections:
        if _c.start[1] not in _parts[_c.start[0]] or _c.end[1] not in _parts[_c.end[0]]:
            raise RuntimeError(f"fmus.models: {_system.name}: connection {_c} names a variable its parts lack")
    for _name, _kind, _component, _variable in _system.connectors:
        if _variable not in _parts[_component]:
            raise RuntimeError(f"fmus.models: {_system.name}: connector {_name} names {_component}.{_variable}")
if not all(math.isfinite(v.start) for m in MODELS.values() for v in m.variables if v.start is not None):
    raise RuntimeError("fmus.models: a start value is not finite")

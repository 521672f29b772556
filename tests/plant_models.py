"""Plants the tests build with usvcosim's FMU tooling, as a user's would be: the thesis's vessel with other
variable names and units (`RENAMED`: what plant.variables maps), a vessel that brings its own low-level
control (`KINEMATIC`, tests/fmus/kinematic: plant.interface = reference), and SSP archives edited to be
wrong in one way each."""

from __future__ import annotations

import math
import zipfile
from dataclasses import replace
from pathlib import Path

from usvcosim.fmus.models import BASE, PlantModel, Variable
from usvcosim.fmus.units import KNOT

DEG = 180.0 / math.pi  # degrees per radian
KN = 1.0 / KNOT  # knots per m/s
HERE = Path(__file__).resolve().parent

#: the thesis's vessel, its variables renamed and in other units: FMU value = scale x model value + offset
RENAMES: dict[str, tuple[str, str | None, float, float]] = {
    "throttle": ("throttle_pct", "%", 100.0, 0.0),
    "nozzle": ("nozzle_cmd", None, 1.0, 0.0),
    "north": ("x", "m", 1.0, 0.0),
    "east": ("y", "m", 1.0, 0.0),
    "heading": ("psi_deg", "deg", DEG, 0.0),
    "surge": ("u_kn", "kn", KN, 0.0),
    "sway": ("v_kn", "kn", KN, 0.0),
    "yaw_rate": ("r_deg_s", "deg/s", DEG, 0.0),
    "north_0": ("x0", "m", 1.0, 0.0),
    "east_0": ("y0", "m", 1.0, 0.0),
    "heading_0": ("psi0_deg", "deg", DEG, 0.0),
    "surge_0": ("u0_kn", "kn", KN, 0.0),
    "sway_0": ("v0_kn", "kn", KN, 0.0),
    "yaw_rate_0": ("r0_deg_s", "deg/s", DEG, 0.0),
}


def _renamed(v: Variable) -> Variable:
    if v.name not in RENAMES:
        return v
    name, unit, scale, offset = RENAMES[v.name]
    start = None if v.start is None else scale * v.start + offset
    return replace(v, name=name, unit=unit, scale=scale, offset=offset, start=start)


RENAMED = PlantModel(name="renamed-vessel", identifier="renamed_vessel",
                     description="The thesis's vessel with other variable names and units",
                     variables=tuple(_renamed(v) for v in BASE.variables))
#: the mapping a scenario gives for RENAMED (units from the FMU's own declarations, none for nozzle_cmd)
RENAMED_VARIABLES = {signal: name for signal, (name, _, _, _) in RENAMES.items()}


def _p(name: str, field: str, start: float, unit: str, description: str, scale: float = 1.0) -> Variable:
    return Variable(name, "parameter", field, description, unit, start * scale, "fixed", scale=scale)


KINEMATIC = PlantModel(
    name="kinematic-vessel", identifier="kinematic_vessel",
    description="A vessel with its own speed and heading control (first-order speed, saturated heading loop)",
    sources=str(HERE / "fmus" / "kinematic"),
    variables=(
        Variable("speed_ref", "input", "speed_ref", "Speed reference", "kn", 0.0, scale=KN),
        Variable("heading_ref_deg", "input", "heading_ref", "Heading reference", "deg", 0.0, scale=DEG),
        Variable("x", "output", "x", "North", "m"),
        Variable("y", "output", "y", "East", "m"),
        Variable("psi_deg", "output", "heading", "Heading, wrapped", "deg", scale=DEG),
        Variable("u", "output", "u", "Speed", "m/s"),
        Variable("v", "output", "sway", "Sway (none)", "m/s"),
        Variable("r", "output", "r", "Yaw rate", "rad/s"),
        _p("x0", "x_0", 0.0, "m", "Initial north"),
        _p("y0", "y_0", 0.0, "m", "Initial east"),
        _p("psi0_deg", "psi_0", 0.0, "deg", "Initial heading", DEG),
        _p("u0", "u_0", 0.0, "m/s", "Initial speed"),
        _p("v0", "v_0", 0.0, "m/s", "Initial sway (ignored)"),
        _p("r0", "r_0", 0.0, "rad/s", "Initial yaw rate"),
        _p("t_speed", "t_speed", 10.0, "s", "Speed time constant"),
        _p("t_yaw", "t_yaw", 2.0, "s", "Yaw-rate time constant"),
        _p("k_heading", "k_heading", 0.3, "1/s", "Heading gain"),
        _p("yaw_rate_max", "yaw_rate_max", 0.1, "rad/s", "Yaw-rate limit"),
        _p("internal_step", "internal_step", 0.01, "s", "RK4 step"),
    ))
KINEMATIC_VARIABLES = {"surge_ref": "speed_ref", "heading_ref": "heading_ref_deg", "north": "x", "east": "y",
                       "heading": "psi_deg", "surge": "u", "sway": "v", "yaw_rate": "r", "north_0": "x0",
                       "east_0": "y0", "heading_0": "psi0_deg", "surge_0": "u0", "sway_0": "v0", "yaw_rate_0": "r0"}


def kinematic_reference(references: list[tuple[float, float]], x0: tuple[float, float, float, float, float],
                        h: float = 0.1, dt: float = 0.01, t_speed: float = 10.0, t_yaw: float = 2.0,
                        k: float = 0.3, r_max: float = 0.1) -> list[tuple[float, float, float, float, float]]:
    """The oracle: tests/fmus/kinematic's equations integrated here (RK4, the references held over each step),
    from (x, y, psi, u, r) = x0 under each (speed, heading) reference: the states after every step."""
    def wrap(a: float) -> float:
        w = math.fmod(a + math.pi, 2.0 * math.pi)
        if w <= 0.0:
            w += 2.0 * math.pi
        return w - math.pi

    def deriv(s: tuple[float, ...], u_ref: float, psi_ref: float) -> tuple[float, ...]:
        x, y, psi, u, r = s
        return (u * math.cos(psi), u * math.sin(psi), r, (u_ref - u) / t_speed,
                (max(-r_max, min(r_max, k * wrap(psi_ref - psi))) - r) / t_yaw)

    s = x0
    out = []
    n = int(math.floor(h / dt + 1e-9))
    for u_ref, psi_ref in references:
        for step in [dt] * n + ([h - n * dt] if h - n * dt > 1e-12 * dt else []):
            k1 = deriv(s, u_ref, psi_ref)
            k2 = deriv(tuple(a + 0.5 * step * b for a, b in zip(s, k1, strict=True)), u_ref, psi_ref)
            k3 = deriv(tuple(a + 0.5 * step * b for a, b in zip(s, k2, strict=True)), u_ref, psi_ref)
            k4 = deriv(tuple(a + step * b for a, b in zip(s, k3, strict=True)), u_ref, psi_ref)
            s = tuple(a + step / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                      for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True))
        out.append(s)
    return out


def edited_ssp(src: str | Path, dst: Path, ssd=None, drop: tuple[str, ...] = (),
               replace_member: dict[str, bytes] | None = None) -> Path:
    """A copy of an SSP archive with its SystemStructure.ssd through `ssd` (text -> text), the members in
    `drop` left out and those in `replace_member` replaced."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = (replace_member or {}).get(item.filename, zin.read(item.filename))
            if item.filename == "SystemStructure.ssd" and ssd is not None:
                data = ssd(data.decode()).encode()
            zout.writestr(item, data)
    return dst

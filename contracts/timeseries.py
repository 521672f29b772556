"""timeseries.csv: the columns of a run's one-row-per-step file, as a contract.

Row k holds t_k, every vessel's state stamped k (the state at t_k) and its command stamped k (held
over [t_k, t_k+1)); with a mission the formation and path errors (thesis fig. 8.5); with obstacles
their ground truth; with COLAV the decision of the first COLAV instance. Floats are written with
repr() (the shortest text that round-trips), empty where a value is missing. The recorder writes it,
the results read it: both take the column names from here.
"""

from __future__ import annotations

from pydantic_core import to_json

from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.topology import colav_enabled

#: Per vessel, from VesselState (same names as the message fields).
STATE_FIELDS: tuple[str, ...] = ("north_m", "east_m", "heading_rad", "surge_mps", "sway_mps", "yaw_rate_rps", "rpm",
                                 "nozzle_angle_rad")
#: Per vessel, from ActuatorCommand: the command, then its autopilot telemetry (same names as the fields).
COMMAND_FIELDS: tuple[str, ...] = ("throttle", "nozzle")
AUTOPILOT_FIELDS: tuple[str, ...] = ("surge_setpoint_mps", "surge_ref_mps", "heading_setpoint_rad", "heading_ref_rad",
                                     "yaw_rate_ref_rps")
#: With a mission: path-following (6.23) and formation errors of the true states against the path the
#: primary controller follows.
FORMATION_COLUMNS: tuple[str, ...] = ("barycenter_north_m", "barycenter_east_m", "path_north_m", "path_east_m",
                                      "path_angle_rad", "along_track_error_m", "cross_track_error_m",
                                      "formation_along_m", "formation_cross_m", "inter_vessel_distance_m", "theta",
                                      "waypoints_reached", "collision_task_active")
#: Per obstacle, ground truth.
OBSTACLE_FIELDS: tuple[str, ...] = ("north_m", "east_m", "course_rad", "speed_mps")
#: With COLAV: the decision of the COLAV instance the primary controller reads.
COLAV_COLUMNS: tuple[str, ...] = ("ca_mode", "critical_mode", "avoidance_course_rad", "safety_angle_rad")

TIME_COLUMN = "t_s"


def vessel_columns(vessel: str) -> list[str]:
    return [f"{vessel}_{f}" for f in (*STATE_FIELDS, *COMMAND_FIELDS, *AUTOPILOT_FIELDS)]


def obstacle_columns(obstacle: str) -> list[str]:
    return [f"{obstacle}_{f}" for f in OBSTACLE_FIELDS]


def timeseries_columns(scenario: Scenario) -> list[str]:
    """The header of timeseries.csv for this scenario, in order."""
    cols = [TIME_COLUMN]
    for v in scenario.vessels:
        cols += vessel_columns(v.name)
    if scenario.mission is not None:
        cols += FORMATION_COLUMNS
    for o in scenario.obstacles:
        cols += obstacle_columns(o.name)
    if colav_enabled(scenario):
        cols += COLAV_COLUMNS
    return cols


def row_text(values: list[float | int | None]) -> str:
    """One row's text (no newline): each float as repr() writes it, an int as its digits, None empty.

    Serialised in one call by pydantic-core (Rust; ~16x faster than repr() per value here), whose
    floats have repr()'s shortest round-trip digits and differ from repr() only in layout below 1e-4
    (`0.00002` for `2e-05`, `1e-7` for `1e-07`) and for non-finite values; those tokens, found with
    bytes.find and a few per row at most, are written with repr() itself. The file is the same byte
    for byte as repr() per value (tests/unit/test_timeseries_text.py checks it against repr())."""
    s = to_json(values, inf_nan_mode="constants")[1:-1]
    if b"e" in s or b"0.0000" in s:
        s = _repr_layout(s)
    if b"N" in s or b"I" in s:  # NaN, Infinity, -Infinity
        s = s.replace(b"NaN", b"nan").replace(b"Infinity", b"inf")
    return s.replace(b"null", b"").decode()


def _repr_layout(s: bytes) -> bytes:
    """The tokens of `s` holding an exponent or written as 0.0000..., rewritten with repr() (a token
    such as 10.00001 is rewritten to itself)."""
    spans: dict[int, int] = {}
    for marker in (b"e", b"0.0000"):
        i = s.find(marker)
        while i >= 0:
            start = s.rfind(b",", 0, i) + 1
            end = s.find(b",", i)
            end = len(s) if end < 0 else end
            spans[start] = end
            i = s.find(marker, end)
    out: list[bytes] = []
    pos = 0
    for start in sorted(spans):
        end = spans[start]
        out += (s[pos:start], repr(float(s[start:end])).encode())
        pos = end
    out.append(s[pos:])
    return b"".join(out)


def whole_rows(raw: bytes) -> tuple[list[str], list[bytes]]:
    """The header's column names and the whole rows of a timeseries.csv's bytes: a row is whole when
    it ends with its newline and has one field per column, so a last row cut short by a crash or a
    full disk is left out wherever the cut fell (the recorder ends every row with a newline; no field
    is quoted). An empty file has no columns."""
    lines = raw.split(b"\n")
    lines.pop()  # what follows the last newline: b"" for a whole file, else a row cut short
    if not lines:
        return [], []
    header = lines[0].decode().split(",")
    commas = len(header) - 1
    return header, [r for r in lines[1:] if r.count(b",") == commas]

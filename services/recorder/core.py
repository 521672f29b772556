"""Recorder core: one `timeseries.csv` row per step, every bus message into the recording.

Row k holds the vessels' states stamped k (the state at t_k) and the commands stamped k (held by
the plant over [t_k, t_k+1)). Floats are written with repr(), the shortest text that round-trips,
so the same inputs give a byte-identical file in every mode.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Protocol

from contracts import topics
from contracts.messages import ActuatorCommand, ColavStatus, FormationStatus, Message, ObstacleTracks, VesselState
from contracts.scenario import Scenario
from services.runtime.core import Core, Need

#: (column suffix, getter on VesselState)
STATE_COLUMNS: tuple[tuple[str, Callable[[VesselState], float | None]], ...] = (
    ("north_m", lambda s: s.north_m),
    ("east_m", lambda s: s.east_m),
    ("heading_rad", lambda s: s.heading_rad),
    ("surge_mps", lambda s: s.surge_mps),
    ("sway_mps", lambda s: s.sway_mps),
    ("yaw_rate_rps", lambda s: s.yaw_rate_rps),
    ("rpm", lambda s: s.rpm),
    ("nozzle_angle_rad", lambda s: s.nozzle_angle_rad),
)
COMMAND_COLUMNS: tuple[tuple[str, Callable[[ActuatorCommand], float | None]], ...] = (
    ("throttle", lambda c: c.throttle),
    ("nozzle", lambda c: c.nozzle),
    ("surge_setpoint_mps", lambda c: c.autopilot.surge_setpoint_mps if c.autopilot else None),
    ("surge_ref_mps", lambda c: c.autopilot.surge_ref_mps if c.autopilot else None),
    ("heading_setpoint_rad", lambda c: c.autopilot.heading_setpoint_rad if c.autopilot else None),
    ("heading_ref_rad", lambda c: c.autopilot.heading_ref_rad if c.autopilot else None),
    ("yaw_rate_ref_rps", lambda c: c.autopilot.yaw_rate_ref_rps if c.autopilot else None),
)


#: Formation columns (thesis fig. 8.5), from the true states and the path the (primary) controller follows.
FORMATION_COLUMNS = ("barycenter_north_m", "barycenter_east_m", "path_north_m", "path_east_m", "path_angle_rad",
                     "along_track_error_m", "cross_track_error_m", "formation_along_m", "formation_cross_m",
                     "inter_vessel_distance_m", "theta", "waypoints_reached", "collision_task_active")


COLAV_COLUMNS = ("ca_mode", "critical_mode", "avoidance_course_rad", "safety_angle_rad")


def formation_values(states: list[VesselState], f: FormationStatus) -> list[float]:
    """Path-following (6.23) and formation errors of the true states against the controller's path."""
    n = len(states)
    bn = sum(s.north_m for s in states) / n
    be = sum(s.east_m for s in states) / n
    c, sn = math.cos(f.path_angle_rad), math.sin(f.path_angle_rad)
    dn, de = bn - f.path_north_m, be - f.path_east_m
    sep_n, sep_e = states[-1].north_m - states[0].north_m, states[-1].east_m - states[0].east_m
    dmin = min(math.hypot(a.north_m - b.north_m, a.east_m - b.east_m)
               for i, a in enumerate(states) for b in states[i + 1:])
    return [bn, be, f.path_north_m, f.path_east_m, f.path_angle_rad, c * dn + sn * de, -sn * dn + c * de,
            c * sep_n + sn * sep_e, -sn * sep_n + c * sep_e, dmin, f.theta, float(f.waypoints_reached),
            float(f.collision_task_active)]


def fmt(x: float | None) -> str:
    return "" if x is None else repr(float(x))


class RecordingSink(Protocol):
    def row(self, values: list[str]) -> None: ...
    def message(self, key: str, message: Message, payload: bytes) -> None: ...


class RecorderCore(Core):
    kind = "recorder"
    in_barrier = False

    def __init__(self, scenario: Scenario, run_id: str, sink: RecordingSink, instance: str = "recorder"):
        super().__init__(instance, run_id, scenario.simulation.step_s)
        self.sink = sink
        self.vessels = [v.name for v in scenario.vessels]
        self._state_keys = [topics.state(run_id, v) for v in self.vessels]
        self._command_keys = [topics.command(run_id, v) for v in self.vessels]
        self._formation_key = None
        if scenario.mission is not None:
            from services.runtime.factory import primary_controller

            self._formation_key = topics.formation(run_id, primary_controller(scenario))
        self.obstacles = [o.name for o in scenario.obstacles]
        self._truth_key = topics.tracks(run_id, ground_truth=True) if self.obstacles else None
        self._colav_key = None
        from services.runtime.factory import colav_enabled, colav_for, primary_controller

        if colav_enabled(scenario):
            self._colav_key = topics.colav(run_id, colav_for(scenario, primary_controller(scenario)))
        self.rows_written = 0
        self.messages_seen = 0

    def columns(self) -> list[str]:
        cols = ["t_s"]
        for v in self.vessels:
            cols += [f"{v}_{name}" for name, _ in STATE_COLUMNS]
            cols += [f"{v}_{name}" for name, _ in COMMAND_COLUMNS]
        if self._formation_key:
            cols += list(FORMATION_COLUMNS)
        for o in self.obstacles:
            cols += [f"{o}_north_m", f"{o}_east_m", f"{o}_course_rad", f"{o}_speed_mps"]
        if self._colav_key:
            cols += list(COLAV_COLUMNS)
        return cols

    def subscriptions(self) -> list[str]:
        return [topics.all_pattern(self.run_id)]

    def publications(self) -> list[str]:
        return []

    def needs(self, k: int) -> list[Need]:
        keys = [*self._state_keys, *self._command_keys]
        keys += [key for key in (self._formation_key, self._truth_key, self._colav_key) if key]
        return [Need(key, k) for key in keys]

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> list[tuple[str, Message]]:
        values = [fmt(round(k * self.step_s, 9))]
        for skey, ckey in zip(self._state_keys, self._command_keys, strict=True):
            state, cmd = inputs.get(skey), inputs.get(ckey)
            values += [fmt(get(state)) if isinstance(state, VesselState) else "" for _, get in STATE_COLUMNS]
            values += [fmt(get(cmd)) if isinstance(cmd, ActuatorCommand) else "" for _, get in COMMAND_COLUMNS]
        if self._formation_key:
            states = [inputs.get(key) for key in self._state_keys]
            f = inputs.get(self._formation_key)
            if isinstance(f, FormationStatus) and all(isinstance(x, VesselState) for x in states):
                values += [fmt(x) for x in formation_values(states, f)]  # type: ignore[arg-type]
            else:
                values += [""] * len(FORMATION_COLUMNS)
        if self._truth_key:
            tracks = inputs.get(self._truth_key)
            by_name = {t.name: t for t in tracks.tracks} if isinstance(tracks, ObstacleTracks) else {}
            for o in self.obstacles:
                t = by_name.get(o)
                values += [fmt(t.north_m), fmt(t.east_m), fmt(t.course_rad), fmt(t.speed_mps)] if t else [""] * 4
        if self._colav_key:
            c = inputs.get(self._colav_key)
            if isinstance(c, ColavStatus):
                values += [str(int(c.ca_mode)), str(int(c.critical_mode)), fmt(c.avoidance_course_rad),
                           fmt(c.safety_angle_rad)]
            else:
                values += [""] * len(COLAV_COLUMNS)
        self.sink.row(values)
        self.rows_written += 1
        self.counters.steps += 1
        return []

    def observe(self, key: str, message: Message, payload: bytes) -> None:
        self.messages_seen += 1
        self.sink.message(key, message, payload)

"""Recorder core: one `timeseries.csv` row per step (columns: contracts.timeseries), every bus message
into the recording.

Row k holds the vessels' states stamped k (the state at t_k) and the commands stamped k (held by
the plant over [t_k, t_k+1)). Floats are written as repr() writes them, the shortest text that
round-trips (contracts.timeseries.row_text), so the same inputs give a byte-identical file in every mode.

A row is written once its step is confirmed: by a lockstep tick whose step is at least its own (the
recorder runs ahead of the clock's confirmation), by a realtime tick, or at the end up to the steps
the run completed. So a run that stops early leaves exactly `summary.steps` rows, never more.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from operator import attrgetter
from typing import Protocol

from foxglove.messages import SceneUpdate

from usvcosim.contracts import topics
from usvcosim.contracts.messages import (
    ActuatorCommand,
    ClockTick,
    ColavStatus,
    CoreReport,
    FormationStatus,
    Message,
    ObstacleTracks,
    ReferenceCommand,
    VesselState,
)
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.timeseries import (
    AUTOPILOT_FIELDS,
    COLAV_COLUMNS,
    COMMAND_FIELDS,
    FORMATION_COLUMNS,
    OBSTACLE_FIELDS,
    STATE_FIELDS,
    row_text,
)
from usvcosim.contracts.topology import colav_enabled, colav_for, command_key, primary_controller
from usvcosim.services.core import Core, Need, Outputs, all_of
from usvcosim.services.scene import SceneBuilder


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


# attrgetter of two or more names returns a tuple (of one name, the bare value): checked on import (an
# `assert` would vanish under python -O)
if min(map(len, (STATE_FIELDS, COMMAND_FIELDS, AUTOPILOT_FIELDS, OBSTACLE_FIELDS))) < 2:
    raise RuntimeError("recorder: a field group of contracts.timeseries has fewer than two fields")
#: the autopilot columns a ReferenceCommand fills (a plant with its own low-level control), by its fields
REFERENCE_COLUMNS = {"surge_setpoint_mps": "surge_mps", "heading_setpoint_rad": "heading_rad",
                     "yaw_rate_ref_rps": "yaw_rate_rps"}
_state_values = attrgetter(*STATE_FIELDS)
_command_values = attrgetter(*COMMAND_FIELDS)
_autopilot_values = attrgetter(*AUTOPILOT_FIELDS)
_obstacle_values = attrgetter(*OBSTACLE_FIELDS)


def _state(m: Message | None) -> VesselState | None:
    return m if isinstance(m, VesselState) else None


class RecordingSink(Protocol):
    """Where the recorder's rows and messages go (services.recorder.writer.RecordingWriter)."""

    def row(self, text: str) -> None: ...
    def message(self, key: str, message: Message, payload: bytes | None) -> None: ...
    def scene(self, update: SceneUpdate, sim_time_s: float) -> None: ...
    def close(self) -> None: ...


class RecorderCore(Core):
    kind = "recorder"
    observer = True

    def __init__(self, scenario: Scenario, run_id: str, sink: RecordingSink, instance: str = "recorder"):
        super().__init__(instance, run_id, scenario)
        self.sink = sink
        self.vessels = [v.name for v in scenario.vessels]
        self._state_keys = [topics.state(run_id, v) for v in self.vessels]
        self._command_keys = [command_key(scenario, run_id, v) for v in self.vessels]
        self._formation_key = (topics.formation(run_id, primary_controller(scenario))
                               if scenario.mission is not None else None)
        self.obstacles = [o.name for o in scenario.obstacles]
        self._truth_key = topics.tracks(run_id, ground_truth=True) if self.obstacles else None
        self._colav_key = (topics.colav(run_id, colav_for(scenario, primary_controller(scenario)))
                           if colav_enabled(scenario) else None)
        self._row_keys = [*self._state_keys, *self._command_keys]
        self._row_keys += [key for key in (self._formation_key, self._truth_key, self._colav_key) if key]
        self._next_keys = [(key, f"{key}#next") for key in self._state_keys]
        self._pending: deque[tuple[int, str]] = deque()  # rows computed, not yet confirmed
        out = scenario.output
        self._scenes = SceneBuilder(scenario) if out.mcap and out.scene_hz > 0 else None
        self._scene_every = max(1, round(1.0 / (out.scene_hz * self.step_s))) if out.scene_hz > 0 else 0
        self.rows = 0

    def subscriptions(self) -> list[str]:
        return [topics.all_pattern(self.run_id)]

    def needs(self, k: int) -> list[Need]:
        # the command the plant applied over [t_k, t_k+1) comes with its state stamped k+1
        return [Need(key, k) for key in self._row_keys] + [Need(key, k + 1, nxt) for key, nxt in self._next_keys]

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        """Row k. The command columns are what the plant applied over [t_k, t_k+1), from its state stamped
        k+1 (realtime has no such state yet when row k is written: there, what the controller sent)."""
        values: list[float | int | None] = [round(k * self.step_s, 9)]
        for (skey, nkey), ckey in zip(self._next_keys, self._command_keys, strict=True):
            state, cmd = inputs.get(skey), inputs.get(ckey)
            after = inputs.get(nkey)
            if isinstance(state, VesselState):
                values += _state_values(state)
            else:
                values += [None] * len(STATE_FIELDS)
            if isinstance(cmd, ActuatorCommand):
                applied = after if isinstance(after, VesselState) and after.applied_throttle is not None else None
                values += ((applied.applied_throttle, applied.applied_nozzle) if applied is not None
                           else _command_values(cmd))
                ap = cmd.autopilot
                values += _autopilot_values(ap) if ap else [None] * len(AUTOPILOT_FIELDS)
            elif isinstance(cmd, ReferenceCommand):  # a plant with its own low-level control: its references
                values += [None] * len(COMMAND_FIELDS)
                values += [getattr(cmd, REFERENCE_COLUMNS[f]) if f in REFERENCE_COLUMNS else None
                           for f in AUTOPILOT_FIELDS]
            else:
                values += [None] * (len(COMMAND_FIELDS) + len(AUTOPILOT_FIELDS))
        if self._formation_key:
            states = all_of(inputs, self._state_keys, VesselState)
            f = inputs.get(self._formation_key)
            if isinstance(f, FormationStatus) and states is not None:
                values += formation_values(states, f)
            else:
                values += [None] * len(FORMATION_COLUMNS)
        tracks = inputs.get(self._truth_key) if self._truth_key else None
        if self._scenes is not None and k % self._scene_every == 0:
            c = inputs.get(self._colav_key) if self._colav_key else None
            t = round(k * self.step_s, 9)
            seen = [_state(inputs.get(key)) for key in self._state_keys]
            self.sink.scene(self._scenes.build(t, seen, tracks.tracks if isinstance(tracks, ObstacleTracks) else [],
                                               c if isinstance(c, ColavStatus) else None), t)
        if self._truth_key:
            by_name = {t.name: t for t in tracks.tracks} if isinstance(tracks, ObstacleTracks) else {}
            for o in self.obstacles:
                track = by_name.get(o)
                values += _obstacle_values(track) if track else [None] * len(OBSTACLE_FIELDS)
        if self._colav_key:
            c = inputs.get(self._colav_key)
            if isinstance(c, ColavStatus):
                values += [int(c.ca_mode), int(c.critical_mode), c.avoidance_course_rad, c.safety_angle_rad]
            else:
                values += [None] * len(COLAV_COLUMNS)
        self._pending.append((k, row_text(values)))
        self.steps += 1
        return []

    def _write(self, through: int | None) -> None:
        """Write the pending rows of steps <= through (all of them for None)."""
        pending = self._pending
        while pending and (through is None or pending[0][0] <= through):
            self.sink.row(pending.popleft()[1])
            self.rows += 1

    def confirm(self, through: int) -> None:
        self._write(through)

    def observe(self, key: str, message: Message, payload: bytes | None) -> None:
        self.sink.message(key, message, payload)
        if isinstance(message, ClockTick):
            self._write(message.header.step)

    def finish(self, completed_steps: int | None = None) -> None:
        """Write the rows of the steps the run completed (every row computed when that is not known:
        in-process, or the runner went away), then close the files."""
        try:
            self._write(None if completed_steps is None else completed_steps - 1)
        finally:
            self.sink.close()

    def report(self) -> CoreReport:
        """`steps` are the rows in timeseries.csv."""
        return CoreReport(steps=self.rows)

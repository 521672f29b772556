"""Controller core: guidance -> autopilot (thesis ch. 4) -> jet demands, for one vessel
(`controller@VESSEL`, the way Odin and Frigg run it, thesis 8.2) or for all (`controller`, central,
thesis 8.1).

Guidance is either a per-vessel plan of heading / speed set-points, or, when the scenario has a
[mission], formation guidance (NSB, ch. 6). A per-vessel instance computes NSB from its own state
and the other vessels' states as received (over the `radio` link), and commands its own vessel
only. Step k reads the states stamped k and publishes the commands stamped k, held by the plant
over [t_k, t_k+1).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

from usvcosim.contracts import topics
from usvcosim.contracts.messages import (
    ActuatorCommand,
    AutopilotTelemetry,
    ColavStatus,
    FormationStatus,
    Header,
    Message,
    ReferenceCommand,
    VesselState,
)
from usvcosim.contracts.scenario import Scenario, SetPoint
from usvcosim.contracts.topology import colav_enabled, colav_for, command_key
from usvcosim.contracts.vessel import ODIN_FRIGG
from usvcosim.services.algorithms.autopilot import Autopilot, yaw_rate_command
from usvcosim.services.algorithms.formation import (
    FormationGuidance,
    FormationTelemetry,
    Kinematics,
    Reference,
    default_offsets,
)
from usvcosim.services.core import Core, Need, Outputs


class Plan:
    """Piecewise-constant heading / speed set-points from the scenario."""

    def __init__(self, points: list[SetPoint], initial_heading_deg: float, initial_speed_mps: float):
        self.points = points or [SetPoint(at_s=0.0, heading_deg=initial_heading_deg,
                                          speed_mps=initial_speed_mps)]
        self.initial = (initial_speed_mps, math.radians(initial_heading_deg))

    def at(self, t: float) -> tuple[float, float]:
        """(speed m/s, heading rad) in force at time t."""
        active = None
        for p in self.points:
            if p.at_s <= t + 1e-9:
                active = p
        if active is None:
            return self.initial
        return active.speed_mps, math.radians(active.heading_deg)


def make_formation_guidance(scenario: Scenario) -> FormationGuidance:
    m, f, g, tr = scenario.mission, scenario.formation, scenario.guidance, scenario.trajectory
    assert m is not None
    return FormationGuidance(
        waypoints=m.waypoints, speed_mps=m.speed_mps,
        offsets=default_offsets(len(scenario.vessels), f.cross_track_offset_m),
        gains_path_frame=f.gains_path_frame, inter_vessel_min_m=f.inter_vessel_min_m,
        inter_vessel_gain=f.inter_vessel_gain, lookahead_mu=g.lookahead_mu, k_theta=g.k_theta,
        inscribed_radius_m=tr.inscribed_radius_m, circle_frequency=tr.circle_frequency,
        step_s=scenario.simulation.step_s, rotation_feedforward=f.rotation_feedforward)


def formation_status(tel: FormationTelemetry, header: Header, vessel: str) -> FormationStatus:
    """The bus message of a formation guidance step, field by field (a renamed field fails here)."""
    return FormationStatus(
        header=header, vessel=vessel, theta=tel.theta, segment=tel.segment, path_north_m=tel.path_north_m,
        path_east_m=tel.path_east_m, path_angle_rad=tel.path_angle_rad, barycenter_north_m=tel.barycenter_north_m,
        barycenter_east_m=tel.barycenter_east_m, along_track_error_m=tel.along_track_error_m,
        cross_track_error_m=tel.cross_track_error_m, los_course_rad=tel.los_course_rad,
        formation_along_m=tel.formation_along_m, formation_cross_m=tel.formation_cross_m,
        inter_vessel_distance_m=tel.inter_vessel_distance_m, collision_task_active=tel.collision_task_active,
        waypoints_reached=tel.waypoints_reached, next_waypoint=tel.next_waypoint, route_finished=tel.route_finished,
        avoiding=tel.avoiding)


def state_kinematics(s: VesselState) -> Kinematics:
    return Kinematics(s.north_m, s.east_m, s.heading_rad, s.surge_mps, s.sway_mps)


GuidanceOutput = tuple[list[Reference], FormationTelemetry]


class GuidanceStep:
    """A formation guidance's step k: COLAV's path update (6.3.2), then NSB (ch. 6) from every vessel's
    state. Per-vessel controllers that step in one process and are handed the same messages (the same
    objects: no link between them and the plants and COLAV) share one: the first to step k computes it,
    the others take its result, which is what their own guidance would have computed bit for bit (the
    same state from the same inputs since step 0). Handed other messages at the same step, it refuses."""

    def __init__(self, guidance: FormationGuidance):
        self.guidance = guidance
        self.shared = False
        self._last: tuple[tuple[int, ...], GuidanceOutput] | None = None

    def __call__(self, k: int, t_s: float, states: list[VesselState], colav: Message | None) -> GuidanceOutput:
        key = (k, id(colav), *map(id, states)) if self.shared else None
        last = self._last
        if key is not None and last is not None and last[0][0] == k:
            if last[0] != key:
                raise RuntimeError(f"step {k}: the controllers sharing a formation guidance were handed "
                                   "different messages")
            return last[1]
        kin = [state_kinematics(s) for s in states]
        if isinstance(colav, ColavStatus):
            self.guidance.apply_colav(colav.ca_mode, colav.avoidance_course_rad, colav.path_update, kin,
                                      (colav.obstacle, colav.turn, colav.critical_mode), colav.speed_mps)
        out = self.guidance.step(t_s, kin)
        if key is not None:
            self._last = (key, out)
        return out


class ControllerCore(Core):
    kind = "controller"
    messages = (ActuatorCommand, ReferenceCommand, FormationStatus)

    def __init__(self, scenario: Scenario, run_id: str, vessel: str | None = None):
        """vessel=None: the central controller for every vessel."""
        super().__init__(f"controller@{vessel}" if vessel else "controller", run_id, scenario)
        self.all_vessels = [v.name for v in scenario.vessels]
        self.controlled = [vessel] if vessel else list(self.all_vessels)
        specs = {v.name: v for v in scenario.vessels}
        self.guidance = GuidanceStep(make_formation_guidance(scenario)) if scenario.mission else None
        self.plans = {v: Plan(specs[v].plan, specs[v].heading_deg, specs[v].surge_mps) for v in self.controlled}
        # the thesis's autopilot for the vessels whose plant takes both jets' demands; a plant with its own
        # low-level control (plant.interface = reference) takes the guidance's references instead
        self.autopilots = {v: Autopilot(scenario.controller, ODIN_FRIGG, self.step_s, specs[v].surge_mps,
                                        math.radians(specs[v].heading_deg)) for v in self.controlled
                           if scenario.plant_of(v).interface == "actuator"}
        read = self.all_vessels if self.guidance else self.controlled
        self._state_keys = {v: topics.state(run_id, v) for v in read}
        self._command_keys = {v: command_key(scenario, run_id, v) for v in self.controlled}
        self._formation_key = topics.formation(run_id, vessel)
        self._colav_key = None
        if self.guidance is not None and colav_enabled(scenario):
            self._colav_key = topics.colav(run_id, colav_for(scenario, vessel))

    def share(self, earlier: Sequence[Core], direct: Callable[[Core, str], bool]) -> None:
        """One formation guidance for the per-vessel controllers of one process that read the same keys
        (every vessel's state, the same COLAV) as published: the first's, stepped once a step."""
        if self.guidance is None or self.vessel is None:
            return
        reads = self.subscriptions()
        for core in earlier:
            if (isinstance(core, ControllerCore) and core.guidance is not None and core.vessel is not None
                    and core.subscriptions() == reads and all(direct(c, key) for c in (core, self) for key in reads)):
                core.guidance.shared = True
                self.guidance = core.guidance
                return

    @classmethod
    def keys_published(cls, scenario: Scenario, run_id: str, vessel: str | None) -> list[str]:
        """The commands of the vessels it controls and, with a mission, its FormationStatus."""
        controlled = [vessel] if vessel else [v.name for v in scenario.vessels]
        formation = [topics.formation(run_id, vessel)] if scenario.mission is not None else []
        return [command_key(scenario, run_id, v) for v in controlled] + formation

    def subscriptions(self) -> list[str]:
        return list(self._state_keys.values()) + ([self._colav_key] if self._colav_key else [])

    def needs(self, k: int) -> list[Need]:
        needs = [Need(key, k) for key in self._state_keys.values()]
        return needs + ([Need(self._colav_key, k)] if self._colav_key else [])

    def step(self, k: int, inputs: Mapping[str, Message | None]) -> Outputs:
        states: dict[str, VesselState] = {}
        for v, key in self._state_keys.items():
            s = inputs.get(key)
            if not isinstance(s, VesselState):
                return []  # realtime, before every state it needs has arrived: nothing to act on
            states[v] = s
        t = k * self.step_s
        status: list[tuple[str, Message]] = []
        if self.guidance is not None:
            colav = inputs.get(self._colav_key) if self._colav_key else None
            refs, tel = self.guidance(k, t, [states[v] for v in self.all_vessels], colav)
            setpoints = {v: (r.surge_mps, r.heading_rad) for v, r in zip(self.all_vessels, refs, strict=True)}
            status.append((self._formation_key, formation_status(
                tel, self.header(self._formation_key, self.stamp(k)), self.vessel or topics.NONE)))
        else:
            setpoints = {v: self.plans[v].at(t) for v in self.controlled}
        out: list[tuple[str, Message]] = []
        for v in self.controlled:
            s = states[v]
            speed, heading = setpoints[v]
            key = self._command_keys[v]
            autopilot = self.autopilots.get(v)
            if autopilot is None:
                r_d = yaw_rate_command(s.heading_rad, heading, 0.0, self.scenario.controller)
                out.append((key, ReferenceCommand(header=self.header(key, self.stamp(k)), vessel=v, surge_mps=speed,
                                                  heading_rad=heading, yaw_rate_rps=r_d)))
                continue
            ap = autopilot.step(speed, heading, s.heading_rad, s.surge_mps, s.sway_mps, s.yaw_rate_rps)
            telemetry = AutopilotTelemetry(
                surge_setpoint_mps=speed, surge_ref_mps=ap.surge_ref_mps, heading_setpoint_rad=heading,
                heading_ref_rad=ap.heading_ref_rad, yaw_rate_ref_rps=ap.yaw_rate_ref_rps, tau_u_n=ap.tau_u_n,
                tau_r_nm=ap.tau_r_nm)
            out.append((key, ActuatorCommand(header=self.header(key, self.stamp(k)), vessel=v,
                                             throttle=ap.throttle, nozzle=ap.nozzle, autopilot=telemetry)))
        self.steps += 1
        return out + status

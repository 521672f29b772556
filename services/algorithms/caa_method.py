"""The thesis's method as a COLAV method (`colav.method = "caa"`, the default): constant avoidance angle with
COLREGS (ch. 5; the mode machine algorithms.colav, the cones and the way out algorithms.colav_geometry).
Its parameters are the scenario's `[colav]` section itself; it commands a course, never a speed."""

from __future__ import annotations

from pydantic import BaseModel

from usvcosim.contracts.scenario import Colav as ColavSection
from usvcosim.contracts.scenario import Scenario
from usvcosim.services.algorithms.colav import Colav
from usvcosim.services.algorithms.colav_geometry import ColavParameters
from usvcosim.services.algorithms.colav_method import ColavDecision, ColavInput, ColavMethod, Encounter


class ConstantAvoidanceAngle(ColavMethod):
    name = "caa"
    Parameters = ColavSection

    def __init__(self, parameters: BaseModel, scenario: Scenario):
        super().__init__(parameters, scenario)
        if not isinstance(parameters, ColavSection):
            raise TypeError("the constant avoidance angle takes the [colav] section")
        speed = scenario.mission.speed_mps if scenario.mission is not None else 0.0
        self.logic = Colav(ColavParameters.of(parameters, speed, scenario.trajectory.inscribed_radius_m))

    def decide(self, view: ColavInput) -> ColavDecision:
        r = view.route
        d = self.logic.step(view.t_s, view.system, r.desired_course_rad, view.tracks, r.turning, r.following_rad)
        return ColavDecision(ca_mode=d.ca_mode, critical_mode=d.critical_mode, course_rad=d.avoidance_course,
                             obstacle=d.obstacle, colregs=d.colregs, turn=d.turn, safety_angle_rad=d.safety_angle,
                             distance_m=d.distance_m, t_cpa_s=d.t_cpa_s)

    def encounters(self) -> list[Encounter]:
        return self.logic.log

"""The scenario's `[colav]` section: which COLAV method runs and the parameters of the thesis's constant
avoidance angle with COLREGs (ch. 5; defaults the thesis 8.2 values). Part of the scenario file
(contracts.scenario); validated with it."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from usvcosim.contracts.base import KindName, Section


class Colav(Section):
    """COLAV: which method (`method`) and, for the default one, the thesis's constant avoidance angle with
    COLREGs (ch. 5), its parameters (defaults are the thesis 8.2 values; those after `placement` are this
    project's additions to the method: docs/colav.md). Another method's parameters are its own table under
    `methods`."""

    method: str = Field("caa", description="The COLAV method: caa (the thesis's constant avoidance angle), sbmpc "
                        "(Johansen et al. 2016), a method of an installed package (entry-point group "
                        "usvcosim.colav_methods) or \"package.module:Class\"")
    methods: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="Each method's own parameters, [colav.methods.<name>], validated by the "
        "method's model; caa's are this section's")

    d_ca_m: float = Field(345.0, gt=0.0, description="d_ca (5.12): 300 m + 40 m formation + 5 m hull")
    d_critical_m: float = Field(195.0, gt=0.0, description="d_critical (5.26)")
    alpha_o_deg: float = Field(22.5, gt=0.0, lt=90.0, description="alpha_o, pi/8")
    alpha_critical_deg: float = Field(52.5, gt=0.0, lt=90.0, description="critical safety angle, 7 pi/24")
    min_distance_m: float = Field(0.0, ge=0.0, description="delta; > 0 sets alpha_o from it (5.28-5.31)")
    min_distance_method: Literal["tangent", "cpa"] = Field(
        "tangent", description="'cpa': alpha_o = atan(delta / d_CPA) (5.31); 'tangent': exact tangent to delta + R_o")
    epsilon_overtake_deg: float = Field(0.0, ge=0.0, description="epsilon_overtake (5.25)")
    tie_band_deg: float = Field(2.0, ge=0.0, description="nearest-edge ties within this band turn starboard")
    static_speed_mps: float = Field(0.2, ge=0.0, description="obstacles slower than this are static")
    critical_extra_hysteresis_s: float = Field(10.0, ge=0.0, description="extra time in CA after critical mode")
    hull_radius_m: float = Field(5.0, ge=0.0, description="added to half the inter-vessel distance")
    path_update: Literal["continue", "restart"] = Field("continue", description="suggestion 2 (6.57) or 1 (6.56)")
    placement: Literal["central", "per-vessel"] = "central"
    tracks_from: KindName = Field(
        "traffic", description="The service kind whose sensed obstacle tracks COLAV reads: traffic's, or a "
        "plug-in kind's that publishes its own (a sonar, a radar tracker) under [kinds]")
    t_ca_s: float = Field(45.0, ge=0.0, description="Also enter CA mode when the CPA of an obstacle on collision "
                          "course is less than this away (fast targets); 0: d_ca only, as the thesis")
    give_way_early: bool = Field(True, description="Rule 16 (early action): a vessel the formation gives way to "
                                 "(give-way, head-on) is avoided beyond d_ca once its CPA is nearer than the passing "
                                 "distance the cone guards at d_ca (d_ca sin alpha_o) and less than t_ca_s plus the "
                                 "turn to its cone's edge on R_c (90 deg at most) away; false: d_ca only, as the "
                                 "thesis")
    slow_down_mps: float = Field(1.5, ge=0.0, description="Rule 8(e): for a vessel the formation gives way to "
                                 "whose way out to starboard is more than 90 deg off its course, or whose turn is "
                                 "predicted to fall short of the distance the cone guards at d_ca by more than "
                                 "cpa_margin_m, hold the course and slacken speed, no lower than this, until it "
                                 "has passed ahead; 0: course only")
    slow_down_decel_mps2: float = Field(0.25, gt=0.0, description="How fast the formation slackens speed, for "
                                        "that prediction (the built-in plant's jets at idle: 5 -> 2.7 m/s in 10 s)")
    cpa_margin_m: float = Field(30.0, ge=0.0, description="On collision course by the CPA: d_CPA below the system "
                                "radius + obstacle radius + this")
    stand_on_tcpa_s: float = Field(60.0, ge=0.0, description="Stand-on / overtaken: act (critical mode) once the "
                                   "CPA is less than this away and the other has not given way (rule 17(a)(ii)); "
                                   "0: only at d_critical, as the thesis")
    stand_on_margin_m: float = Field(50.0, ge=0.0, description="Stand-on / overtaken: the other is on collision "
                                     "course (rule 17) when its d_CPA is below the system radius + obstacle radius "
                                     "+ this: one passing closer than the safe range (the score's r_min) is not "
                                     "taking appropriate action")
    stand_on_watch_s: float = Field(15.0, ge=0.0, description="Stand-on / overtaken: that action only after the "
                                    "other has held its course and speed this long (rule 17(a)(ii): once it is "
                                    "apparent it does not give way)")
    give_way_change_deg: float = Field(5.0, gt=0.0, description="A change of the other's course larger than this "
                                       "is taken as action and restarts the watch")
    give_way_change_mps: float = Field(0.5, gt=0.0, description="A change of the other's speed larger than this "
                                       "is taken as action and restarts the watch")
    exit_margin_deg: float = Field(2.0, ge=0.0, description="Leave CA mode only when the desired course is this far "
                                   "outside the cone (hysteresis)")
    reentry_delay_s: float = Field(15.0, ge=0.0, description="Do not enter CA mode again for an obstacle this soon "
                                   "after leaving it (unless it is within d_critical on collision course)")
    retarget_margin_deg: float = Field(1.0, ge=0.0, description="Turn again when the held avoidance course leads "
                                       "this far into the cone")
    predict_turn_deg: float = Field(60.0, ge=0.0, le=180.0, description="A way out needing a larger turn is checked "
                                    "against the predicted motion (the turn on R_c, then straight)")
    predict_horizon_s: float = Field(120.0, gt=0.0, le=600.0, description="How far ahead that prediction looks")

    @property
    def hull_contact_m(self) -> float:
        """Two vessels whose centres are this close or closer touch (two hull discs of hull_radius_m)."""
        return 2.0 * self.hull_radius_m

    @model_validator(mode="after")
    def _critical_inside(self) -> Colav:
        if self.d_critical_m >= self.d_ca_m:
            raise ValueError("d_critical_m must be smaller than d_ca_m (5.26)")
        return self

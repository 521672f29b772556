"""Service cores without Zenoh: step order, the in-process executor, closed-loop autopilot tracking."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from usvcosim.contracts import topics
from usvcosim.contracts.messages import ActuatorCommand, VesselState
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.core import Core, Need
from usvcosim.services.kinds import build_core, check_schedule, service_instances
from usvcosim.services.results.timeseries import read_timeseries
from usvcosim.services.runtime.inprocess import InProcessRun

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "autopilot-step.toml"


def test_service_instances_of_a_two_vessel_scenario():
    sc = load_scenario(SCENARIO)
    # in the step order of their kinds
    assert service_instances(sc) == ["controller@odin", "controller@frigg", "plant@odin", "plant@frigg", "recorder"]
    central = load_scenario(SCENARIO, ['plant.placement="central"', 'formation.placement="central"'])
    assert service_instances(central) == ["controller", "plant", "recorder"]


def test_a_per_vessel_plant_steps_only_its_vessel(tmp_path):
    sc = load_scenario(SCENARIO)
    plant = build_core("plant@frigg", sc, "r", tmp_path)
    try:
        assert plant.subscriptions() == [topics.command("r", "frigg")]
        assert plant.publications() == [topics.state("r", "frigg")]
        assert [m.vessel for _, m in plant.initial_outputs()] == ["frigg"]
    finally:
        plant.finish()
    with pytest.raises(ValueError, match="'plant@nemo' is not a service of this scenario"):
        build_core("plant@nemo", sc, "r", tmp_path)


def test_real_cores_pass_the_schedule_check(tmp_path):
    sc = load_scenario(SCENARIO)
    cores = [build_core(i, sc, "r", tmp_path) for i in service_instances(sc)]
    try:
        check_schedule(cores)
    finally:
        for c in cores:
            c.finish()


class _Greedy(Core):
    """A controller that wants the plant's state of the step it is computing: impossible."""

    kind = "controller"

    def subscriptions(self):
        return []

    def publications(self):
        return [topics.command("r", "odin"), topics.command("r", "frigg")]

    def needs(self, k):
        return [Need(topics.state("r", "odin"), k + 1)]

    def step(self, k, inputs):
        return []


CENTRAL_PLANT = ['plant.placement="central"']


def test_schedule_check_rejects_a_deadlocking_need(tmp_path):
    sc = load_scenario(SCENARIO, CENTRAL_PLANT)
    plant = build_core("plant", sc, "r", tmp_path)
    try:
        with pytest.raises(ValueError, match="produces it in step"):
            check_schedule([plant, _Greedy("controller@odin", "r", sc)])
        with pytest.raises(ValueError, match="which no service publishes"):
            check_schedule([plant])
    finally:
        plant.finish()


def test_plant_core_applies_command_k_and_stamps_state_k_plus_1(tmp_path):
    sc = load_scenario(SCENARIO, CENTRAL_PLANT)
    plant = build_core("plant", sc, "r", tmp_path)
    try:
        (k0, s0), _ = plant.initial_outputs()
        assert s0.header.step == 0 and s0.east_m == -20.0
        cmd_key = topics.command("r", "odin")
        h = plant.header(cmd_key, 0)
        inputs = {cmd_key: ActuatorCommand(header=h, vessel="odin", throttle=1.0, nozzle=0.5),
                  topics.command("r", "frigg"): ActuatorCommand(header=h, vessel="frigg", throttle=0.0,
                                                                nozzle=0.5)}
        out = dict(plant.step(0, inputs))
        odin, frigg = out[topics.state("r", "odin")], out[topics.state("r", "frigg")]
        assert isinstance(odin, VesselState) and odin.header.step == 1
        assert odin.rpm > frigg.rpm  # the commands went to the right instances
    finally:
        plant.finish()


def run_in_process(tmp_path, overrides=()):
    sc = load_scenario(SCENARIO, list(overrides))
    run = InProcessRun(sc, "r", tmp_path)
    try:
        run.run(sc.simulation.steps)
    finally:
        run.finish()
    return read_timeseries(tmp_path / "timeseries.csv")


def test_in_process_autopilot_tracks_speed_and_heading_steps(tmp_path):
    d = run_in_process(tmp_path)
    t = d["t_s"]
    assert len(t) == 1200 and t[1] == 0.1
    for v in ("odin", "frigg"):
        at = lambda s: int(round(s / 0.1))  # noqa: E731
        # speed step 0 -> 5 m/s: within 0.05 m/s after 35 s, no overshoot beyond 2 %
        assert d[f"{v}_surge_mps"][at(39.9)] == pytest.approx(5.0, abs=0.05)
        assert d[f"{v}_surge_mps"][: at(40)].max() < 5.1
        # heading step 0 -> 45 deg at t = 40 s: within 1 deg after 25 s, overshoot < 5 deg
        psi = [math.degrees(x) for x in d[f"{v}_heading_rad"]]
        assert psi[at(70)] == pytest.approx(45.0, abs=1.0)
        assert max(psi[at(40): at(80)]) < 50.0
        # back to 0 deg and 4 m/s at t = 80 s
        assert psi[at(119.9)] == pytest.approx(0.0, abs=1.0)
        assert d[f"{v}_surge_mps"][at(119.9)] == pytest.approx(4.0, abs=0.05)
        # actuator demands stay inside their ranges with margin (thesis fig. 8.2: throttle < 75 %)
        assert d[f"{v}_throttle"].max() < 0.75 and 0.0 <= d[f"{v}_nozzle"].min()
        # the turn to starboard (positive heading change) needs a negative nozzle angle
        assert min(d[f"{v}_nozzle"][at(40): at(50)]) < 0.5


def test_in_process_is_deterministic(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    run_in_process(a, ["simulation.duration_s=20"])
    run_in_process(b, ["simulation.duration_s=20"])
    assert (a / "timeseries.csv").read_bytes() == (b / "timeseries.csv").read_bytes()


def decode_protobuf(schema, data: bytes):
    """A protobuf message decoded with the FileDescriptorSet its MCAP schema carries (no generated code)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return cls.FromString(data)


def test_recording_is_readable_and_complete(tmp_path):
    from mcap.reader import make_reader

    run_in_process(tmp_path, ["simulation.duration_s=5"])
    with open(tmp_path / "recording.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics_seen = {c.topic for c in summary.channels.values()}
        schemas = {s.name: s.encoding for s in summary.schemas.values()}
        scenes = [(schema, m) for schema, channel, m in reader.iter_messages() if channel.topic == "/scene"]
        count = sum(1 for _ in reader.iter_messages()) - len(scenes)
    assert topics.state("r", "odin") in topics_seen and topics.command("r", "frigg") in topics_seen
    assert schemas == {"VesselState": "jsonschema", "ActuatorCommand": "jsonschema",
                       "foxglove.SceneUpdate": "protobuf"}
    assert count == 2 * 51 + 2 * 50  # states 0..50, commands 0..49
    with open(tmp_path / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 50 and rows[0]["odin_east_m"] == "-20.0"
    # the scene, every 0.5 s of simulated time (output.scene_hz = 2), decoded with its own schema: the
    # hulls where the CSV has them (x = north, y = -east), to scale
    assert [m.log_time for _, m in scenes] == [int(k * 1e8) for k in range(0, 50, 5)]
    update = decode_protobuf(scenes[-1][0], scenes[-1][1].data)
    row = rows[45]
    odin = next(e for e in update.entities if e.id == "vessel/odin")
    cube = odin.cubes[0]
    assert (cube.pose.position.x, -cube.pose.position.y) == (float(row["odin_north_m"]), float(row["odin_east_m"]))
    assert (cube.size.x, cube.size.y) == (10.5, 3.5)


def test_a_vessel_that_starts_at_speed_starts_at_the_trim_shaft_speed(tmp_path):
    """surge_0 = 5 m/s: the jets start at the RPM whose thrust balances the hull drag (3.9a, 3.13,
    3.17), so with that throttle and the nozzle centred the vessel holds its speed from t = 0."""
    from usvcosim.contracts.vessel import ODIN_FRIGG

    sc = load_scenario(ROOT / "scenarios" / "formation-route.toml")
    plant = build_core("plant@odin", sc, "r", tmp_path)
    try:
        (_, s0), = plant.initial_outputs()
        trim = ODIN_FRIGG.trim_rpm(5.0)
        assert s0.rpm == pytest.approx(trim) and 1000.0 < trim < 1096.0  # 1096 RPM holds 5.1445 m/s
        key = topics.command("r", "odin")
        throttle = (trim - ODIN_FRIGG.rpm_min) / (ODIN_FRIGG.rpm_max - ODIN_FRIGG.rpm_min)  # (3.11)
        state = s0
        for k in range(600):
            cmd = ActuatorCommand(header=plant.header(key, k), vessel="odin", throttle=throttle, nozzle=0.5)
            ((_, state),) = plant.step(k, {key: cmd})
        assert state.surge_mps == pytest.approx(5.0, abs=1e-6) and state.rpm == pytest.approx(trim)
    finally:
        plant.finish()
    assert ODIN_FRIGG.trim_rpm(0.0) == ODIN_FRIGG.rpm_min


@pytest.mark.parametrize("scenario", ["autopilot-step.toml", "default.toml", "formation-three.toml"])
@pytest.mark.parametrize("placement", ["per-vessel", "central"])
def test_the_keys_an_instance_is_allowed_to_put_are_the_keys_its_core_publishes(tmp_path, scenario, placement):
    """The router's access control comes from keys_published without building a core: it must be the same."""
    from usvcosim.services.kinds import owned_keys

    over = [f'plant.placement="{placement}"', f'formation.placement="{placement}"']
    sc = load_scenario(ROOT / "scenarios" / scenario, over)
    for instance, keys in owned_keys(sc, "r").items():
        core = build_core(instance, sc, "r", tmp_path / instance)
        try:
            assert sorted(core.publications()) == sorted(keys), instance
        finally:
            core.finish()

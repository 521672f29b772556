"""Contracts: messages, key expressions, schemas and the scenario file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from usvcosim.contracts import topics
from usvcosim.contracts.messages import (
    CONTRACT_MESSAGES,
    ActuatorCommand,
    Header,
    MalformedMessage,
    VesselState,
    encode,
)
from usvcosim.contracts.overrides import ScenarioError
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.contracts.schemas_export import check_schemas
from usvcosim.services.kinds import decode, message_types

ROOT = Path(__file__).resolve().parents[2]


def header(**kw):
    base = dict(run_id="r1", source="plant", seq=3, step=7, sim_time_s=0.7, sent_ns=123)
    return Header(**{**base, **kw})


def test_message_round_trip_is_exact():
    msg = VesselState(header=header(), vessel="odin", north_m=0.1 + 0.2, east_m=-1e-17, heading_rad=math.pi,
                      surge_mps=5.144471258768943, sway_mps=0.0, yaw_rate_rps=-0.001)
    back = decode("state", encode(msg))
    assert back == msg and back.north_m == 0.1 + 0.2


def test_every_topic_has_a_message_type_and_schema_file():
    """The registry's table: the runtime's protocol messages and the built-in kinds' own, each with its
    exported JSON Schema."""
    assert set(message_types()) == {"state", "command", "reference", "formation", "tracks", "colav", "tick", "done",
                                    "status", "control", "telemetry", "clock_offset", "deadline_miss"}
    assert set(message_types().values()) == set(CONTRACT_MESSAGES)
    for cls in CONTRACT_MESSAGES:
        assert (ROOT / "contracts" / "schemas" / f"{cls.__name__}.json").exists()


def test_checked_in_schemas_are_up_to_date():
    assert check_schemas() == [], "run: usvcosim export-schemas"


@pytest.mark.parametrize("payload, why", [
    (b"not json", "Invalid JSON"),
    (b'{"header": {}}', "header.run_id"),
    (b'{"header": {"version": 1, "run_id": "r", "source": "c", "seq": 0, "step": 0, "sim_time_s": 0.0,'
     b' "sent_ns": 0}, "vessel": "odin", "throttle": 0.5, "nozzle": 0.5, "boost": 1}', "boost"),
    (b'{"header": {"version": 1, "run_id": "r", "source": "c", "seq": 0, "step": 0, "sim_time_s": 0.0,'
     b' "sent_ns": 0}, "vessel": "odin", "throttle": 1.5, "nozzle": 0.5}', "throttle"),
    (b'{"header": {"version": 2, "run_id": "r", "source": "c", "seq": 0, "step": 0, "sim_time_s": 0.0,'
     b' "sent_ns": 0}, "vessel": "odin", "throttle": 0.5, "nozzle": 0.5}', "version"),
])
def test_malformed_payloads_are_rejected_with_the_reason(payload, why):
    with pytest.raises(MalformedMessage, match=why):
        decode("command", payload)


def test_non_finite_values_are_rejected():
    with pytest.raises(ValueError):
        ActuatorCommand(header=header(), vessel="odin", throttle=float("nan"), nozzle=0.5)
    ok = encode(ActuatorCommand(header=header(), vessel="odin", throttle=0.5, nozzle=0.5))
    with pytest.raises(MalformedMessage):
        decode("command", ok.replace(b'"throttle":0.5', b'"throttle":NaN'))


def test_key_scheme():
    assert topics.state("r1", "odin") == "usvcosim/r1/plant/odin/state"
    assert topics.command("r1", "frigg") == "usvcosim/r1/controller/frigg/command"
    assert topics.done("r1", "controller@odin") == "usvcosim/r1/controller.odin/_/done"
    k = topics.parse(topics.tick("r1"))
    assert (k.run, k.service, k.vessel, k.topic) == ("r1", "clock", "_", "tick")
    assert topics.matches(topics.all_pattern("r1"), topics.state("r1", "odin"))
    assert topics.matches("usvcosim/r1/plant/*/state", topics.state("r1", "odin"))
    assert not topics.matches("usvcosim/r1/plant/*/state", topics.command("r1", "odin"))
    assert not topics.matches(topics.all_pattern("r1"), topics.state("r2", "odin"))
    assert topics.matches(topics.done_pattern("r1"), topics.done("r1", "plant"))
    with pytest.raises(ValueError):
        topics.parse("other/r1/plant/odin/state")


def test_no_key_string_is_built_outside_topics():
    offenders = []
    for path in (ROOT / "services").rglob("*.py"):
        text = path.read_text()
        if '"usvcosim/' in text or "f\"usvcosim/" in text or "'usvcosim/" in text:
            offenders.append(str(path))
    assert offenders == []


def test_algorithms_never_import_zenoh():
    pure = [ROOT / "services" / "controller", ROOT / "services" / "plant", ROOT / "services" / "recorder",
            ROOT / "contracts"]
    for folder in pure:
        for path in folder.rglob("*.py"):
            assert "import zenoh" not in path.read_text(), path


def write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


MINIMAL = """
name = "t"
[[vessels]]
name = "odin"
"""


def test_scenario_defaults_are_the_thesis_values(tmp_path):
    sc = load_scenario(write(tmp_path, MINIMAL))
    assert sc.simulation.step_s == 0.1 and sc.simulation.mode == "lockstep"
    assert sc.plant.fmu == "odin-frigg-3dof"
    assert sc.simulation.steps == 1200


def test_wrong_key_names_its_path(tmp_path):
    text = MINIMAL + "hedding_deg = 3.0\n[[vessels.plan]]\nat_s = 0.0\nheading_deg = 1.0\nspeed_mps = 2.0\nboost = 1\n"
    with pytest.raises(ScenarioError) as err:
        load_scenario(write(tmp_path, text))
    assert "vessels[0].hedding_deg: Extra inputs are not permitted" in str(err.value)
    assert "vessels[0].plan[0].boost: Extra inputs are not permitted" in str(err.value)


def test_wrong_value_names_its_path_and_reason(tmp_path):
    text = MINIMAL.replace('name = "t"', 'name = "t"\n[simulation]\nstep_s = -0.1\nmode = "fast"')
    with pytest.raises(ScenarioError) as err:
        load_scenario(write(tmp_path, text))
    msg = str(err.value)
    assert "simulation.step_s: Input should be greater than 0" in msg
    assert "simulation.mode: Input should be 'lockstep' or 'realtime'" in msg


def test_set_overrides_are_validated_like_the_file(tmp_path):
    p = write(tmp_path, MINIMAL)
    sc = load_scenario(p, ["simulation.duration_s=30", "vessels[0].east_m=-20", 'plant.fmu="x.fmu"'])
    # a relative path given with --set is relative to where it was typed (the working folder)
    assert sc.simulation.duration_s == 30.0 and sc.vessels[0].east_m == -20.0
    assert sc.plant.fmu == str((Path.cwd() / "x.fmu").resolve())
    with pytest.raises(ScenarioError, match="simulation.duration_s: Input should be greater than 0"):
        load_scenario(p, ["simulation.duration_s=0"])
    with pytest.raises(ScenarioError, match="no such key path"):
        load_scenario(p, ["vessels[3].east_m=1"])
    with pytest.raises(ScenarioError, match="expected key=value"):
        load_scenario(p, ["simulation.duration_s"])


def test_duplicate_vessels_and_assumption_4_1_are_checked(tmp_path):
    with pytest.raises(ScenarioError, match="duplicate vessel name"):
        load_scenario(write(tmp_path, MINIMAL + '[[vessels]]\nname = "odin"\n'))
    with pytest.raises(ScenarioError, match="Assumption 4.1"):
        load_scenario(write(tmp_path, MINIMAL + "[controller]\nk_heading = 0.01\nyaw_rate_limit_rps = 0.1\n"))
    with pytest.raises(ScenarioError, match="vessel name"):
        load_scenario(write(tmp_path, MINIMAL.replace('"odin"', '"od/in"')))


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(write(tmp_path, "name = [\n"))
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "none.toml")


def test_shipped_scenarios_are_valid():
    for p in (ROOT / "scenarios").rglob("*.toml"):
        if "campaigns" in p.relative_to(ROOT / "scenarios").parts:  # campaign files, tested with campaigns
            continue
        load_scenario(p)


def test_plant_interface_schema_is_exported():
    doc = json.loads((ROOT / "contracts" / "schemas" / "plant_interface.json").read_text())
    assert {v["name"] for v in doc["variables"]} >= {"throttle", "nozzle", "north", "yaw_rate_0"}


def test_the_scenario_digest_is_what_every_participant_agrees_on():
    """A service loads the runner's scenario.json (its plant FMU resolved to the built file) or the same
    file itself (a built-in name, a container's path): the same digest. Any setting changed: another."""
    from usvcosim.contracts.scenario_file import load_scenario, scenario_digest, scenario_document, validate_scenario
    from usvcosim.services.kinds import prepare

    path = Path(__file__).resolve().parents[2] / "scenarios" / "default.toml"
    scenario = load_scenario(path)
    resolved = prepare(scenario)
    assert resolved.plant.fmu != scenario.plant.fmu  # the runner's: a path
    reloaded = validate_scenario(json.loads(json.dumps(scenario_document(resolved))), "scenario.json", "/elsewhere")
    assert scenario_digest(scenario) == scenario_digest(resolved) == scenario_digest(reloaded)
    for change in ("colav.alpha_o_deg=30", "simulation.duration_s=100", "obstacles[0].speed_mps=4.5",
                   "plant.fmi_version=3"):
        assert scenario_digest(load_scenario(path, [change])) != scenario_digest(scenario), change

"""Hundreds of generated bad scenarios - mutated keys, types, ranges, names - each refused with the key
path it is about, never a traceback: in-process (all of them) and through the command line (a sample)."""

from __future__ import annotations

import copy
import random
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest

from usvcosim.contracts.overrides import ScenarioError
from usvcosim.contracts.scenario_file import validate_scenario

ROOT = Path(__file__).resolve().parents[2]
BASE = tomllib.loads((ROOT / "scenarios" / "default.toml").read_text())

# (path, bad value): out of range, wrong type, or not allowed together
BAD_VALUES: list[tuple[str, Any]] = [
    ("simulation.duration_s", -1.0), ("simulation.duration_s", "long"), ("simulation.step_s", 0.0),
    ("simulation.step_s", 2.0), ("simulation.mode", "fast"), ("simulation.real_time_factor", 0.0),
    ("simulation.seed", -3), ("simulation.report_every", 0), ("simulation.report_every", 5000),
    ("simulation.barrier_timeout_s", -1.0), ("plant.fmi_version", 4), ("plant.placement", "everywhere"),
    ("plant.parameters", {"m": "heavy"}), ("plant.parameters", {"m": float("inf")}),
    ("controller.k_p_surge", 0.0), ("controller.k_heading", -1.0), ("controller.yaw_rate_limit_rps", 10.0),
    ("controller.surge_ref", {"omega_rps": -1.0}), ("mission.speed_mps", 0.0), ("mission.speed_mps", 30.0),
    ("mission.waypoints", [[0.0, 0.0]]), ("mission.waypoints", [[0.0, 0.0], [0.1, 0.1]]),
    ("mission.waypoints", "north"), ("formation.cross_track_offset_m", -5.0),
    ("formation.gains_path_frame", [0.0, 1.0]),
    ("formation.placement", "wherever"), ("formation.sweep", "net"), ("guidance.lookahead_mu", 0.0),
    ("trajectory.inscribed_radius_m", -125.0), ("colav.d_ca_m", 100.0), ("colav.alpha_o_deg", 95.0),
    ("colav.alpha_critical_deg", 0.0), ("colav.min_distance_method", "guess"), ("colav.placement", "cloud"),
    ("colav.t_ca_s", -1.0), ("colav.exit_margin_deg", -2.0), ("traffic.max_turn_rate_deg_s", 0.0),
    ("traffic.update_rate_hz", -1.0), ("output.plots", "maybe"), ("links", {"wifi": {"delay_s": 1.0}}),
    ("links", {"radio": {"loss": 1.0}}), ("links", {"radio": {"jitter_distribution": "pareto"}}),
    ("links", {"radio": {"delay_s": -0.1}}), ("vessels", []), ("obstacles", "none"),
]
NAME_VALUES = ["", "odin frigg", "odin/2", "o*", "a.b", "x@y", "émile", "-"]


def path_set(doc: dict, path: str, value: Any) -> None:
    node = doc
    parts = path.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value


def mutations(n: int, seed: int = 2026) -> list[tuple[str, dict]]:
    """n bad documents, each with the key path it is bad at."""
    rng = random.Random(seed)
    out: list[tuple[str, dict]] = []
    sections = [k for k, v in BASE.items() if isinstance(v, dict)]
    while len(out) < n:
        doc = copy.deepcopy(BASE)
        kind = rng.randrange(6)
        if kind == 0:  # a bad value
            path, value = rng.choice(BAD_VALUES)
            path_set(doc, path, value)
        elif kind == 1:  # an unknown key in a section, or at the top
            section = rng.choice([*sections, None])
            key = rng.choice(["sped", "duraton_s", "colour", "d_CA_m", "x"])
            path = f"{section}.{key}" if section else key
            path_set(doc, path, 1)
        elif kind == 2:  # a bad vessel or obstacle name
            which = rng.choice(["vessels", "obstacles"])
            i = rng.randrange(len(doc[which]))
            doc[which][i]["name"] = rng.choice(NAME_VALUES)
            path = f"{which}[{i}].name"
        elif kind == 3:  # a wrong type for a vessel's or obstacle's number
            which = rng.choice(["vessels", "obstacles"])
            i = rng.randrange(len(doc[which]))
            key = rng.choice(["north_m", "east_m", "speed_mps" if which == "obstacles" else "surge_mps"])
            doc[which][i][key] = rng.choice(["ten", [1.0], {"v": 1}, None, float("nan")])
            path = f"{which}[{i}].{key}"
        elif kind == 4:  # a name clash
            doc["obstacles"][0]["name"] = doc["vessels"][rng.randrange(2)]["name"]
            path = "obstacles[0].name"
        else:  # a required key missing
            which = rng.choice(["obstacles", "vessels"])
            i = rng.randrange(len(doc[which]))
            key = "north_m" if which == "obstacles" else "name"
            del doc[which][i][key]
            path = f"{which}[{i}].{key}"
        out.append((path, doc))
    return out


CASES = mutations(240)


def test_there_are_hundreds_of_distinct_cases():
    assert len(CASES) == 240 and len({p for p, _ in CASES}) > 60


@pytest.mark.parametrize("index", range(len(CASES)))
def test_every_bad_scenario_names_its_key_path(index):
    path, doc = CASES[index]
    with pytest.raises(ScenarioError) as err:
        validate_scenario(doc, "fuzz")
    text = "\n".join(err.value.problems)
    # the mutated key path, or the section / list item it sits in
    head = path.split(".")[0].split("[")[0]
    assert path in text or any(line.startswith(head) for line in err.value.problems), (path, text)
    assert "<root>" not in text
    assert all(": " in line for line in err.value.problems)


@pytest.mark.parametrize("index", range(0, len(CASES), 20))
def test_the_command_line_answers_with_exit_2_and_no_traceback(index, tmp_path):
    import json

    _, doc = CASES[index]
    scenario = tmp_path / "bad.json"
    scenario.write_text(json.dumps(doc))
    # the runner's scenario.json format is a scenario too: usvcosim service reads it
    proc = subprocess.run([sys.executable, "-m", "usvcosim", "service", "recorder", "--connect", "tcp/127.0.0.1:1",
                           "--run", "r1", "--scenario", str(scenario)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    toml = tmp_path / "bad.toml"
    toml.write_text(_as_toml(doc))
    for cmd in (["validate", str(toml)], ["run", str(toml), "--out", str(tmp_path / "o")]):
        proc = subprocess.run([sys.executable, "-m", "usvcosim", *cmd], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert "usvcosim: error:" in proc.stderr


def _as_toml(doc: dict) -> str:
    """Enough TOML for these documents (tables, arrays of tables, scalars, inline values)."""
    import json

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, float) and v != v:
            return "nan"
        if isinstance(v, float) and v in (float("inf"), -float("inf")):
            return "inf" if v > 0 else "-inf"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{json.dumps(k)} = {value(x)}" for k, x in v.items()) + "}"
        if v is None:
            return '"null"'
        return repr(v)

    lines = [f"{k} = {value(v)}" for k, v in doc.items() if not isinstance(v, (dict, list)) or (
        isinstance(v, list) and not all(isinstance(x, dict) for x in v)) or (isinstance(v, list) and not v)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{json.dumps(kk)} = {value(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                lines.append(f"[[{k}]]")
                lines += [f"{json.dumps(kk)} = {value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"

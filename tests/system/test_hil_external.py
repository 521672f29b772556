"""Hardware-in-the-loop hook: `usvcosim run --external controller@odin` leaves Odin's controller to
an outside participant. Here that participant is an independent Zenoh client that knows only the
published JSON Schemas (contracts/schemas/) and the documented key scheme - not the project's
Python models - as a C++ rig or a Rust tool would."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import time
import uuid
from pathlib import Path

import jsonschema
import zenoh

ROOT = Path(__file__).resolve().parents[2]
SCHEMAS = ROOT / "contracts" / "schemas"


def validator(name: str) -> jsonschema.protocols.Validator:
    schema = json.loads((SCHEMAS / f"{name}.json").read_text())
    return jsonschema.Draft202012Validator(schema)


def zenoh_peer(endpoint: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    return conf


def test_an_external_json_schema_client_replaces_a_controller(tmp_path):
    out = tmp_path / "run"
    run_id = f"hil-{uuid.uuid4().hex[:8]}"
    scenario = ROOT / "scenarios" / "autopilot-step.toml"
    runner = subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(scenario), "--out", str(out),
                               "--quiet", "--no-plots", "--external", "controller@odin",
                               "--run-id", run_id, "--set", "simulation.duration_s=20"],
                              cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    v_state, v_tick, v_control = validator("VesselState"), validator("ClockTick"), validator("RunControl")
    v_command, v_done, v_status = validator("ActuatorCommand"), validator("StepDone"), validator("ServiceStatus")
    try:
        deadline = time.monotonic() + 60
        while not (out / "run.json").exists():
            assert runner.poll() is None, runner.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        info = json.loads((out / "run.json").read_text())
        assert info["run_id"] == run_id and info["external"] == ["controller@odin"]
        base = f"usvcosim/{run_id}"
        inbox: queue.SimpleQueue = queue.SimpleQueue()
        sent: dict[int, list[tuple[object, bytes]]] = {}
        seq = {"command": 0, "done": 0}
        steps = 0

        def header(step: int, kind: str) -> dict:
            seq[kind] += 1
            return {"version": 1, "run_id": run_id, "source": "controller@odin", "seq": seq[kind], "step": step,
                    "sim_time_s": round(step * 0.1, 9), "sent_ns": time.time_ns()}

        with zenoh.open(zenoh_peer(info["endpoint"])) as session:
            subs = [session.declare_subscriber(k, lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes())))
                    for k in (f"{base}/plant/odin/state", f"{base}/clock/_/tick", f"{base}/runner/_/control")]
            block = zenoh.CongestionControl.BLOCK
            cmd_pub = session.declare_publisher(f"{base}/controller/odin/command", congestion_control=block)
            done_pub = session.declare_publisher(f"{base}/controller.odin/_/done", congestion_control=block)
            status_pub = session.declare_publisher(f"{base}/controller.odin/_/status", congestion_control=block)
            token = session.liveliness().declare_token(f"{base}/controller.odin/_/alive")
            states: dict[int, dict] = {}
            horizon, every, final = -1, 1, 0
            stop = False
            while not stop:
                key, payload = inbox.get(timeout=60)
                msg = json.loads(payload)
                if key.endswith("/state"):
                    v_state.validate(msg)
                    states[msg["header"]["step"]] = msg
                elif key.endswith("/tick"):
                    v_tick.validate(msg)
                    horizon = max(horizon, msg["horizon"])
                    every, final = msg["report_every"], msg["final_step"]
                    if msg["resend"]:
                        for k in sorted(k for k in sent if k >= msg["header"]["step"] - 1):
                            for pub, data in sent[k]:
                                pub.put(data)
                else:
                    v_control.validate(msg)
                    stop = True
                    break
                # lockstep: answer step k once its input (Odin's state stamped k) is in and k <= the horizon;
                # confirm every report_every-th step and the last
                while steps <= horizon and steps in states:
                    command = {"header": header(steps, "command"), "vessel": "odin", "throttle": 0.625,
                               "nozzle": 0.5}
                    v_command.validate(command)
                    sent[steps] = [(cmd_pub, json.dumps(command).encode())]
                    if steps % every == 0 or steps == final:
                        done = {"header": header(steps, "done"), "service": "controller@odin", "compute_ns": 1}
                        v_done.validate(done)
                        sent[steps].append((done_pub, json.dumps(done).encode()))
                    for pub, data in sent[steps]:
                        pub.put(data)
                    steps += 1
            status = {"header": header(steps, "done"), "service": "controller@odin", "pid": 0, "state": "stopped",
                      "detail": "json-schema client", "report": {"steps": steps}}
            v_status.validate(status)
            status_pub.put(json.dumps(status).encode())
            time.sleep(0.2)
            token.undeclare()
            for s in subs:
                s.undeclare()
        _, err = runner.communicate(timeout=60)
    finally:
        if runner.poll() is None:
            runner.kill()
    assert runner.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["services"]["controller@odin"]["external"] is True
    assert summary["services"]["controller@odin"]["steps"] == 200
    rows = (out / "timeseries.csv").read_text().splitlines()
    header_row = rows[0].split(",")
    odin_throttle = header_row.index("odin_throttle")
    frigg_throttle = header_row.index("frigg_throttle")
    assert all(r.split(",")[odin_throttle] == "0.625" for r in rows[1:])  # the external commands were applied
    assert len({r.split(",")[frigg_throttle] for r in rows[1:]}) > 10  # Frigg keeps its own autopilot

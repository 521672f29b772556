"""An external participant as a C++ rig or a Rust tool would write it: a plain Zenoh client that knows
only the published JSON Schemas (contracts/schemas/), the documented key scheme and the credential
file the runner wrote for it (<out>/credentials/<instance>.json) - not the project's Python models.
It plays controller@odin (a constant command) and follows the documented lockstep protocol."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import jsonschema
import zenoh

ROOT = Path(__file__).resolve().parents[1]
SCHEMAS = ROOT / "contracts" / "schemas"


def validator(name: str) -> jsonschema.protocols.Validator:
    return jsonschema.Draft202012Validator(json.loads((SCHEMAS / f"{name}.json").read_text()))


def client_config(endpoint: str, user: str | None = None, password: str | None = None) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("connect/exit_on_failure", "true")
    conf.insert_json5("connect/timeout_ms", "3000")
    if user is not None:
        conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
    return conf


def start_run(out: Path, run_id: str, *extra: str, external: str = "controller@odin") -> tuple[subprocess.Popen, dict]:
    """Start a run of the autopilot scenario that waits for `external`; returns the process and run.json."""
    runner = subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(ROOT / "scenarios" / "autopilot-step.toml"),
                               "--out", str(out), "--quiet", "--no-plots", "--external", external, "--run-id", run_id,
                               *extra], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "run.json").exists():
        assert runner.poll() is None, runner.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    return runner, json.loads((out / "run.json").read_text())


class ExternalController:
    """controller@odin from outside: answers each step k once Odin's state stamped k is in and k is within
    the horizon, confirms the report steps, re-sends on a resend tick, stops on RunControl. `at_step(k,
    self)` runs after step k's command (tests use it to try what a hostile participant would)."""

    def __init__(self, info: dict, at_step: Callable[[int, ExternalController], None] | None = None,
                 throttle: float = 0.625):
        self.info = info
        self.run_id = info["run_id"]
        self.base = f"usvcosim/{self.run_id}"
        cred = json.loads(Path(info["credentials"]["controller@odin"]).read_text())
        self.endpoint, self.user, self.password = cred["endpoint"], cred["user"], cred["password"]
        self.at_step = at_step
        self.throttle = throttle
        self.seq = {"command": 0, "done": 0, "status": 0}
        self.sent: dict[int, list[tuple[object, bytes]]] = {}
        self.steps = 0
        self.v = {n: validator(n) for n in ("VesselState", "ClockTick", "RunControl", "ActuatorCommand", "StepDone",
                                            "ServiceStatus")}

    def header(self, step: int, kind: str, source: str = "controller@odin") -> dict:
        self.seq[kind] += 1
        return {"version": 1, "run_id": self.run_id, "source": source, "seq": self.seq[kind], "step": step,
                "sim_time_s": round(step * 0.1, 9), "sent_ns": time.time_ns()}

    def command(self, step: int, vessel: str = "odin", source: str = "controller@odin", throttle: float | None = None
                ) -> bytes:
        msg = {"header": self.header(step, "command", source), "vessel": vessel,
               "throttle": self.throttle if throttle is None else throttle, "nozzle": 0.5}
        self.v["ActuatorCommand"].validate(msg)
        return json.dumps(msg).encode()

    def serve(self) -> None:
        inbox: queue.SimpleQueue = queue.SimpleQueue()
        with zenoh.open(client_config(self.endpoint, self.user, self.password)) as session:
            self.session = session
            subs = [session.declare_subscriber(k, lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes())))
                    for k in (f"{self.base}/plant/odin/state", f"{self.base}/clock/_/tick",
                              f"{self.base}/runner/_/control")]
            block = zenoh.CongestionControl.BLOCK
            self.cmd_pub = session.declare_publisher(f"{self.base}/controller/odin/command", congestion_control=block)
            done_pub = session.declare_publisher(f"{self.base}/controller.odin/_/done", congestion_control=block)
            status_pub = session.declare_publisher(f"{self.base}/controller.odin/_/status", congestion_control=block)
            token = session.liveliness().declare_token(f"{self.base}/controller.odin/_/alive")
            states: dict[int, dict] = {}
            horizon, every, final = -1, 1, 0
            while True:
                key, payload = inbox.get(timeout=60)
                msg = json.loads(payload)
                if key.endswith("/state"):
                    self.v["VesselState"].validate(msg)
                    states[msg["header"]["step"]] = msg
                elif key.endswith("/tick"):
                    self.v["ClockTick"].validate(msg)
                    horizon = max(horizon, msg["horizon"])
                    every, final = msg["report_every"], msg["final_step"]
                    if msg["resend"]:
                        for k in sorted(k for k in self.sent if k >= msg["header"]["step"] - 1):
                            for pub, data in self.sent[k]:
                                pub.put(data)
                else:
                    self.v["RunControl"].validate(msg)
                    break
                while self.steps <= horizon and self.steps in states:
                    k = self.steps
                    self.sent[k] = [(self.cmd_pub, self.command(k))]
                    if k % every == 0 or k == final:
                        done = {"header": self.header(k, "done"), "service": "controller@odin", "compute_ns": 1}
                        self.v["StepDone"].validate(done)
                        self.sent[k].append((done_pub, json.dumps(done).encode()))
                    for pub, data in self.sent[k]:
                        pub.put(data)
                    if self.at_step is not None:
                        self.at_step(k, self)
                    self.steps += 1
            status = {"header": self.header(self.steps, "status"), "service": "controller@odin", "pid": 0,
                      "state": "stopped", "detail": "json-schema client", "report": {"steps": self.steps}}
            self.v["ServiceStatus"].validate(status)
            status_pub.put(json.dumps(status).encode())
            time.sleep(0.2)
            token.undeclare()
            for s in subs:
                s.undeclare()

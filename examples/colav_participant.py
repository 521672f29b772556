"""A COLAV method of your own, in any language: this one is Python, but it uses only `zenoh` and `json` - no
usvcosim import - as a C++, Rust or MATLAB participant would. It takes the `colav` service's place in a
run (docs/colav-methods.md, "Any language"):

    usvcosim run scenarios/default.toml --external colav --out runs/mine &
    python examples/colav_participant.py runs/mine/run.json

It joins with the credentials the runner wrote for it (run.json names the file), reads every vessel's
state, the sensed obstacle tracks and the formation's route status, and publishes a ColavStatus per step
(contracts/schemas/ColavStatus.json), following the lockstep protocol (docs/timing-and-hil.md): step k
once its inputs stamped k are in and k is within the clock's horizon, a `done` on the report steps, its
outputs again on a resend tick, the stop on RunControl.

The method: when an obstacle's closest point of approach to the formation's barycenter is nearer than
PASS_M within LOOK_AHEAD_S, turn TURN_DEG to starboard of the route's course and hold it until that
point is behind; then back to the route.
"""

from __future__ import annotations

import json
import math
import queue
import sys
import time
from pathlib import Path

import zenoh

PASS_M = 150.0  # act for an obstacle whose closest point of approach is nearer than this
LOOK_AHEAD_S = 150.0  # and less than this far ahead
TURN_DEG = 35.0  # to starboard of the route's course


def client(cred: dict) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([cred["endpoint"]]))
    conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": cred["user"], "password": cred["password"]}))
    return conf


def barycenter(states: list[dict]) -> tuple[float, float, float, float]:
    """(north, east, velocity north, velocity east) of the formation: the mean of the vessels'."""
    n = len(states)
    vn = sum(s["surge_mps"] * math.cos(s["heading_rad"]) - s["sway_mps"] * math.sin(s["heading_rad"]) for s in states)
    ve = sum(s["surge_mps"] * math.sin(s["heading_rad"]) + s["sway_mps"] * math.cos(s["heading_rad"]) for s in states)
    return (sum(s["north_m"] for s in states) / n, sum(s["east_m"] for s in states) / n, vn / n, ve / n)


def cpa(own: tuple[float, float, float, float], track: dict) -> tuple[float, float]:
    """(time to the closest point of approach, the distance there), both moving at constant velocity."""
    pn, pe = track["north_m"] - own[0], track["east_m"] - own[1]
    vn = track["speed_mps"] * math.cos(track["course_rad"]) - own[2]
    ve = track["speed_mps"] * math.sin(track["course_rad"]) - own[3]
    v2 = vn * vn + ve * ve
    t = -(pn * vn + pe * ve) / v2 if v2 > 1e-9 else 0.0
    return t, math.hypot(pn + vn * t, pe + ve * t)


class Participant:
    def __init__(self, run: dict):
        self.run_id = run["run_id"]
        self.base = f"usvcosim/{self.run_id}"
        scenario = json.loads(Path(run["scenario"]).read_text())
        self.vessels = [v["name"] for v in scenario["vessels"]]
        self.step_s = scenario["simulation"]["step_s"]
        wp = scenario["mission"]["waypoints"]
        self.first_leg = math.atan2(wp[1][1] - wp[0][1], wp[1][0] - wp[0][0])
        self.cred = json.loads(Path(run["credentials"]["colav"]).read_text())
        self.seq: dict[str, int] = {}
        self.avoiding: str | None = None  # the obstacle the formation turns for
        self.course = 0.0  # the course held while it does

    def header(self, kind: str, step: int) -> dict:
        self.seq[kind] = self.seq.get(kind, -1) + 1
        return {"version": 1, "run_id": self.run_id, "source": "colav", "seq": self.seq[kind], "step": step,
                "sim_time_s": round(step * self.step_s, 9), "sent_ns": time.time_ns()}

    def decide(self, k: int, states: list[dict], tracks: list[dict], formation: dict | None) -> dict:
        own = barycenter(states)
        route = formation["los_course_rad"] if formation else self.first_leg
        threats = {t["name"]: cpa(own, t) for t in tracks}
        if self.avoiding is not None and threats.get(self.avoiding, (-1.0, 0.0))[0] <= 0.0:
            self.avoiding = None  # its closest point is behind: back to the route
        if self.avoiding is None:
            near = [(tc, name) for name, (tc, dc) in threats.items() if 0.0 < tc < LOOK_AHEAD_S and dc < PASS_M]
            if near:
                self.avoiding = min(near)[1]
                turned = route + math.radians(TURN_DEG)
                self.course = math.atan2(math.sin(turned), math.cos(turned))
        acting = self.avoiding is not None
        return {"header": self.header("colav", k), "vessel": "_", "ca_mode": acting, "critical_mode": False,
                "obstacle": self.avoiding, "turn": "starboard" if acting else "none",
                "avoidance_course_rad": self.course if acting else None, "path_update": "continue",
                "t_cpa_s": threats[self.avoiding][0] if acting else None}

    def serve(self) -> int:
        inbox: queue.SimpleQueue = queue.SimpleQueue()
        keys = [f"{self.base}/plant/{v}/state" for v in self.vessels] + [
            f"{self.base}/traffic/_/tracks", f"{self.base}/controller/{self.vessels[0]}/formation",
            f"{self.base}/clock/_/tick", f"{self.base}/runner/_/control"]
        with zenoh.open(client(self.cred)) as session:
            subs = [session.declare_subscriber(k, lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes())))
                    for k in keys]
            block = zenoh.CongestionControl.BLOCK
            pubs = {name: session.declare_publisher(f"{self.base}/colav/_/{name}", congestion_control=block)
                    for name in ("colav", "done", "status")}
            token = session.liveliness().declare_token(f"{self.base}/colav/_/alive")
            inputs: dict[str, dict[int, dict]] = {"state": {}, "tracks": {}, "formation": {}}
            sent: dict[int, list[tuple[str, bytes]]] = {}
            horizon, every, final, k = -1, 1, 0, 0
            while True:
                key, payload = inbox.get(timeout=120)
                msg = json.loads(payload)
                topic = key.rsplit("/", 1)[1]
                if topic == "tick":
                    horizon, every, final = max(horizon, msg["horizon"]), msg["report_every"], msg["final_step"]
                    if msg["resend"]:  # a stalled barrier: what was produced from the step before on, again
                        for step in sorted(s for s in sent if s >= msg["header"]["step"] - 1):
                            for name, data in sent[step]:
                                pubs[name].put(data)
                elif topic == "control":
                    if msg["scope"] == "all":
                        break
                elif topic == "state":
                    inputs["state"].setdefault(msg["header"]["step"], {})[msg["vessel"]] = msg
                elif topic == "tracks" and not msg["ground_truth"]:
                    inputs["tracks"][msg["header"]["step"]] = msg
                elif topic == "formation":
                    inputs["formation"][msg["header"]["step"]] = msg
                while (k <= horizon and k <= final and len(inputs["state"].get(k, {})) == len(self.vessels)
                       and k in inputs["tracks"] and (k == 0 or k - 1 in inputs["formation"])):
                    states = [inputs["state"][k][v] for v in self.vessels]
                    out = [("colav", json.dumps(self.decide(k, states, inputs["tracks"][k]["tracks"],
                                                            inputs["formation"].get(k - 1))).encode())]
                    if k % every == 0 or k == final:
                        done = {"header": self.header("done", k), "service": "colav", "compute_ns": 0}
                        out.append(("done", json.dumps(done).encode()))
                    for name, data in out:
                        pubs[name].put(data)
                    sent[k] = out
                    for old in [s for s in sent if s < k - 2 * every - 2]:
                        del sent[old]
                    k += 1
            status = {"header": self.header("status", k), "service": "colav", "pid": 0, "state": "stopped",
                      "detail": "examples/colav_participant.py", "report": {"steps": k}}
            pubs["status"].put(json.dumps(status).encode())
            time.sleep(0.2)
            token.undeclare()
            for s in subs:
                s.undeclare()
        return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit("usage: python examples/colav_participant.py RUN_DIR/run.json")
    path = Path(sys.argv[1])
    deadline = time.monotonic() + 60
    while not path.exists() and time.monotonic() < deadline:  # the runner writes it once it is up
        time.sleep(0.1)
    raise SystemExit(Participant(json.loads(path.read_text())).serve())

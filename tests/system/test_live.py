"""The live view (`usvcosim run --live`), seen by a real client of the Foxglove WebSocket protocol
(https://github.com/foxglove/ws-protocol, spec v1): subprotocol negotiation, `advertise`,
`subscribe`, binary `messageData`; the scene decoded with the protobuf schema the server sends."""

from __future__ import annotations

import base64
import json
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

websockets = pytest.importorskip("websockets.sync.client")
from websockets.exceptions import ConnectionClosed, InvalidHandshake  # noqa: E402

pytest.importorskip("google.protobuf")

from usvcosim.contracts import topics  # noqa: E402
from usvcosim.services.results.recording import read_messages  # noqa: E402
from usvcosim.services.results.timeseries import read_timeseries  # noqa: E402
from usvcosim.services.runtime.session import free_port  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
#: What the Foxglove app offers: the SDK's protocol (foxglove-sdk >= 0.x speaks it) and the original v1.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


def start(scenario: Path, out: Path, port: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "usvcosim", "run", str(scenario), "--out", str(out), "--quiet",
                             "--no-plots", "--live-port", str(port), *extra], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def decode_protobuf(schema_name: str, descriptor_set: bytes, data: bytes):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(descriptor_set).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name)).FromString(data)


class Client:
    """The protocol, by hand: what Foxglove and Lichtblick do when they open a connection."""

    def __init__(self, port: int, proc: subprocess.Popen, timeout_s: float = 60.0):
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.ws = websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, open_timeout=2,
                                             legacy=True)
                break
            except (OSError, InvalidHandshake):
                assert proc.poll() is None and time.monotonic() < deadline, "the live server never came up"
                time.sleep(0.1)
        assert self.ws.subprotocol in SUBPROTOCOLS
        self.proc = proc
        self.channels: dict[str, dict] = {}  # topic -> channel
        self.subscribed: dict[int, str] = {}  # subscription id -> topic
        self.received: dict[str, list[tuple[int, bytes]]] = {}  # topic -> (log time, payload)

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            except ConnectionClosed as exc:  # the server dropped us: say what the run was doing then
                running = self.proc.poll() is None
                _, err = self.proc.communicate(timeout=120)
                pytest.fail(f"the live server closed the connection ({exc}); the run was "
                            f"{'still running' if running else 'over'}, exit {self.proc.returncode}:\n{err[-3000:]}")
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    for ch in msg["channels"]:
                        self.channels[ch["topic"]] = ch
            else:
                assert frame[0] == MESSAGE_DATA
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                self.received.setdefault(self.subscribed[sub], []).append((log_time, frame[13:]))

    def subscribe(self, *wanted: str, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not all(t in self.channels for t in wanted):
            assert time.monotonic() < deadline, f"not advertised: {set(wanted) - set(self.channels)}"
            self.pump(0.2)
        subs = []
        for topic in wanted:
            sid = len(self.subscribed) + 1
            self.subscribed[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


def test_a_realtime_run_is_live_and_what_arrives_is_what_the_files_hold(tmp_path):
    out, port = tmp_path / "run", free_port()
    proc = start(ROOT / "scenarios" / "thesis" / "give-way.toml", out, port, "--mode", "realtime",
                 "--set", "simulation.duration_s=14", "--set", "simulation.real_time_factor=1.4")
    try:
        client = Client(port, proc)
        run_id = json.loads((out / "run.json").read_text())["run_id"]
        state_topic = topics.state(run_id, "odin")
        client.subscribe("/scene", state_topic)
        client.pump(4.0)
        client.ws.close()
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    scene_channel = client.channels["/scene"]
    assert (scene_channel["schemaName"], scene_channel["encoding"]) == ("foxglove.SceneUpdate", "protobuf")
    assert client.channels[state_topic]["schemaName"] == "VesselState"
    # the timing telemetry is live too: a StepTiming channel per service, the clock probe per service
    assert client.channels["/timing/plant@odin"]["schemaName"] == "StepTiming"
    assert client.channels["/clock/plant@odin"]["schemaName"] == "HostClock"
    assert json.loads(client.channels[state_topic]["schema"])["title"] == "VesselState"  # its JSON Schema
    states, scenes = client.received.get(state_topic, []), client.received.get("/scene", [])
    assert len(states) >= 5 and len(scenes) >= 5  # 4 s at up to 10 per second each

    # every state the viewer got is byte for byte the message the recording holds for that step
    # (realtime: the CSV's row k holds the latest state at tick k and may skip one; the lockstep test
    # below holds the viewer to the CSV row by row)
    recorded: dict[str, dict[int, bytes]] = {"odin": {}, "frigg": {}}
    for ch, m in read_messages(out / "recording.mcap"):
        for v in recorded:
            if ch.topic == topics.state(run_id, v):
                recorded[v][json.loads(m.data)["header"]["step"]] = m.data
    # and the recording misses none: realtime step 0 waits for every route, so each vessel's states run
    # from stamp 0 to the last without a gap (a plant that skipped a tick would be a deadline miss)
    summary = json.loads((out / "summary.json").read_text())
    for v in recorded:
        missing = set(range(summary["steps"])) - set(recorded[v])
        assert 0 in recorded[v] and len(missing) <= summary["timing"]["deadline_misses"], (v, sorted(missing))
    for _, payload in states:
        assert payload == recorded["odin"][json.loads(payload)["header"]["step"]]
    # the scene of tick k draws each hull at the state that was the latest at that tick (stamped k - 1,
    # k or k + 1 in realtime), x = north, y = -east, to scale; the sweep, the target and COLAV are drawn
    descriptor_set = base64.b64decode(scene_channel["schema"])
    for log_time, payload in scenes:
        k = round(log_time / 1e8)
        update = decode_protobuf("foxglove.SceneUpdate", descriptor_set, payload)
        entities = {e.id: e for e in update.entities}
        for v in ("odin", "frigg"):
            cube = entities[f"vessel/{v}"].cubes[0]
            near = {(json.loads(recorded[v][s])["north_m"], json.loads(recorded[v][s])["east_m"])
                    for s in (k - 1, k, k + 1) if s in recorded[v]}
            if k - 1 >= min(recorded[v]):
                assert (cube.pose.position.x, -cube.pose.position.y) in near, (v, k)
            assert (cube.size.x, cube.size.y) == (10.5, 3.5)
        assert {"sweep", "obstacle/target", "colav"} <= entities.keys()


def test_a_viewer_that_leaves_mid_run_changes_nothing(tmp_path):
    """Lockstep: what the viewer gets is the CSV row by row, and its leaving changes no byte of it."""
    scenario = ROOT / "scenarios" / "default.toml"
    out, port = tmp_path / "live", free_port()
    proc = start(scenario, out, port)
    try:
        client = Client(port, proc)
        run_id = json.loads((out / "run.json").read_text())["run_id"]
        state_topic = topics.state(run_id, "frigg")
        client.subscribe("/scene", state_topic)
        client.pump(1.5)
        client.ws.socket.close()  # gone without a goodbye, mid-run
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    states, scenes = client.received.get(state_topic, []), client.received.get("/scene", [])
    assert states and scenes, "nothing arrived before the viewer left"
    d = read_timeseries(out / "timeseries.csv")
    for _, payload in states:
        msg = json.loads(payload)
        k = msg["header"]["step"]
        if k < len(d["t_s"]):  # row k holds the state stamped k
            assert (msg["north_m"], msg["east_m"], msg["heading_rad"]) == (
                d["frigg_north_m"][k], d["frigg_east_m"][k], d["frigg_heading_rad"][k])
    descriptor_set = base64.b64decode(client.channels["/scene"]["schema"])
    for log_time, payload in scenes:
        k = round(log_time / 1e8)
        entities = {e.id: e for e in decode_protobuf("foxglove.SceneUpdate", descriptor_set, payload).entities}
        for v in ("odin", "frigg"):
            p = entities[f"vessel/{v}"].cubes[0].pose.position
            assert (p.x, -p.y) == (d[f"{v}_north_m"][k], d[f"{v}_east_m"][k]), (v, k)
    ref = tmp_path / "ref"
    subprocess.run([sys.executable, "-m", "usvcosim", "run", str(scenario), "--out", str(ref), "--quiet",
                    "--no-plots", "--in-process"], cwd=ROOT, check=True, capture_output=True, timeout=300)
    assert (out / "timeseries.csv").read_bytes() == (ref / "timeseries.csv").read_bytes()
    assert json.loads((out / "summary.json").read_text())["completed"]

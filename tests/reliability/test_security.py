"""Only the run's own participants may speak on its bus. A session without the run's credentials is
refused at connect - by the router and by every service's own listener; an external participant
(with valid credentials for controller@odin) can put only on its own keys; what gets through anyway
is refused and counted by the receivers; none of it changes a number of the run."""

from __future__ import annotations

import json
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import zenoh
from hil import ExternalController, client_config, start_run

SHORT = ("--set", "simulation.duration_s=200")


def listen_endpoints(run_id: str) -> dict[str, str]:
    """The services' own listeners, as any local process can read them (ps)."""
    out = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            words = [w.decode(errors="replace") for w in (proc / "cmdline").read_bytes().split(b"\0")]
        except OSError:
            continue
        if "service" in words and f"--run={run_id}" in words:
            # the process's services, then one listener each (a comma list when they share a process)
            after = words[words.index("service") + 1:]
            served = after[:next((n for n, w in enumerate(after) if w.startswith("--")), len(after))]
            listen = [w.split("=", 1)[1].split(",") for w in words if w.startswith("--listen=")]
            if listen:
                out.update(zip(served, listen[0], strict=True))
    return out


def refused_at_connect(endpoint: str, user: str | None = None, password: str | None = None) -> bool:
    try:
        session = zenoh.open(client_config(endpoint, user, password))
    except zenoh.ZError:
        return True
    session.close()
    return False


def csv(out: Path) -> bytes:
    return (out / "timeseries.csv").read_bytes()


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    """The reference: the external controller doing its job, nothing else."""
    out = tmp_path_factory.mktemp("clean") / "run"
    runner, info = start_run(out, f"clean-{uuid.uuid4().hex[:6]}", *SHORT)
    try:
        ExternalController(info).serve()
        runner.communicate(timeout=60)
    finally:
        if runner.poll() is None:
            runner.kill()
    assert runner.returncode == 0
    return out


def test_sessions_without_the_runs_credentials_are_refused_everywhere(tmp_path, clean):
    """Probed while the run goes on, all at once (each refusal takes the client's connect timeout)."""
    out = tmp_path / "run"
    runner, info = start_run(out, f"sec-{uuid.uuid4().hex[:6]}", *SHORT, "--set", "simulation.barrier_timeout_s=60")
    probed = threading.Event()
    client = ExternalController(info, at_step=lambda k, me: probed.wait(120) if k == 5 else None)
    worker = threading.Thread(target=client.serve)
    try:
        worker.start()
        deadline = time.monotonic() + 30
        while len(listen_endpoints(info["run_id"])) < 4:
            assert time.monotonic() < deadline
            time.sleep(0.1)
        endpoint = info["endpoint"]
        attempts = {"router, no credentials": (endpoint,),
                    "router, wrong password": (endpoint, client.user, "guess"),
                    "router, made-up user": (endpoint, "mallory", "x")}
        for name, listen in listen_endpoints(info["run_id"]).items():
            attempts[f"{name}'s listener, no credentials"] = (listen,)
            # the external participant's own valid credentials open the router only
            attempts[f"{name}'s listener, the external's credentials"] = (listen, client.user, client.password)
        with ThreadPoolExecutor(len(attempts)) as pool:  # at once: each refusal waits out the connect timeout
            probes = dict(zip(attempts, pool.map(lambda a: refused_at_connect(*a), attempts.values()), strict=True))
        probed.set()  # the run holds at step 5 (the external controller's) until the probes are done
        worker.join(timeout=120)
        _, err = runner.communicate(timeout=60)
    finally:
        if runner.poll() is None:
            runner.kill()
    assert runner.returncode == 0, err
    assert len(probes) == 3 + 2 * 4 and all(probes.values()), probes  # plant@odin/frigg, controller@frigg, recorder
    assert csv(out) == csv(clean)


def test_forged_replayed_and_garbage_messages_are_refused_counted_and_harmless(tmp_path, clean):
    out = tmp_path / "run"
    runner, info = start_run(out, f"sec-{uuid.uuid4().hex[:6]}", *SHORT)
    base = f"usvcosim/{info['run_id']}"
    replay: dict[str, bytes] = {}

    attacker: list[zenoh.Session] = []  # a second session with the same credentials (its own puts are
    # not delivered back to it, as they would be to the controller's own session)

    def attack(k: int, me: ExternalController) -> None:
        s = attacker[0]
        if k == 20:  # put on keys it does not own: the router drops them
            s.put(f"{base}/controller/frigg/command", me.command(k, vessel="frigg", source="controller@frigg",
                                                                 throttle=1.0))
            stop = {"header": me.header(k, "status", source="runner"), "command": "stop", "reason": "forged",
                    "completed_steps": k}
            s.put(f"{base}/runner/_/control", json.dumps(stop).encode())
            failed = {"header": me.header(k, "status", source="plant@frigg"), "service": "plant@frigg", "pid": 1,
                      "state": "failed", "detail": "forged"}
            s.put(f"{base}/plant.frigg/_/status", json.dumps(failed).encode())
        own = f"{base}/controller/odin/command"
        if k == 40:  # on its own key: claiming another sender, and garbage
            s.put(own, me.command(k, source="controller@frigg"))
            s.put(own, b"\x00garbage{")
            replay["old"] = me.sent[30][0][1]
        if k == 1900:  # an old message again, long after any resend
            s.put(own, replay["old"])

    try:
        controller = ExternalController(info, at_step=attack)
        attacker.append(zenoh.open(client_config(controller.endpoint, controller.user, controller.password)))
        controller.serve()
        _, err = runner.communicate(timeout=60)
    finally:
        for session in attacker:
            session.close()
        if runner.poll() is None:
            runner.kill()
    assert runner.returncode == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["steps"] == 2000  # the forged stop and the forged failure never arrived
    assert s["services"]["plant@frigg"]["refused"] == {}  # the forged command for Frigg was dropped by the router
    resends = s["timing"]["barrier_resends"]
    for receiver in ("plant@odin", "recorder"):  # both subscribe to Odin's commands
        refused = s["services"][receiver]["refused"]
        assert {k: refused.get(k) for k in ("wrong_source", "malformed")} == {"wrong_source": 1, "malformed": 1}
        # the old message again, once; a barrier resend's duplicate heard late (a loaded machine: the run's
        # first step resent, heard after the resend window) is counted as a replay too - never more of them
        # than the run had resends (a known limit of services.runtime.admission)
        assert 1 <= refused.get("replayed", 0) <= 1 + resends and set(refused) <= {"wrong_source", "malformed",
                                                                                   "replayed"}, (receiver, refused)
    log = "\n".join(p.read_text() for p in (out / "logs").glob("*.log"))
    assert all(f"{r}: refused a message on {base}/controller/odin/command (replayed)" in log
               for r in ("plant@odin", "recorder"))  # the injected replay, refused by both
    assert csv(out) == csv(clean)  # not one number changed

"""`usvcosim router`: a standalone router for a shore station or a vessel computer, with the project's
authentication and access control. Those in its dictionary join and hear each other; a wrong password is
refused at connect; a put on a key its access control does not grant is dropped; SIGTERM stops it with
exit 0; a mistake on its command line is refused with exit 2."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from commands import refused, usvcosim
from procs import in_spawned

from usvcosim.contracts import topics
from usvcosim.services.runtime.security import access_control, user_of
from usvcosim.services.runtime.session import free_port

ROOT = Path(__file__).resolve().parents[2]
RUN = "routertest"


def _exchange(args: tuple[str, str, str]) -> object:
    """In a spawned process: a listener and a talker join the router (the talker with `password`); what
    the listener hears of the talker's puts on its own key and on a key not its own."""
    endpoint, folder, password = args
    import zenoh

    from usvcosim.contracts import topics
    from usvcosim.services.runtime.session import open_linked, peer_config

    def creds(name: str, user: str, pw: str) -> str:
        path = Path(folder) / name
        path.write_text(json.dumps({"user": user, "password": pw}))
        return str(path)

    heard: list[str] = []
    with open_linked(peer_config(endpoint, creds("l.json", user_of("recorder"), "pw-recorder"), fail_fast=True)) as s:
        sub = s.declare_subscriber(f"{topics.PREFIX}/{RUN}/**", lambda smp: heard.append(str(smp.key_expr)))
        try:
            talker = zenoh.open(peer_config(endpoint, creds("t.json", user_of("plant@odin"), password),
                                            fail_fast=True))
        except zenoh.ZError as exc:
            sub.undeclare()
            return f"refused: {exc}"
        with talker:
            time.sleep(0.5)
            own, other = topics.done(RUN, "plant@odin"), topics.done(RUN, "controller@odin")
            for _ in range(5):
                talker.put(own, b"x")
                talker.put(other, b"x")
                time.sleep(0.1)
            time.sleep(0.5)
        sub.undeclare()
    return sorted(set(heard))


@pytest.fixture()
def router(tmp_path):
    users = {user_of("recorder"): "pw-recorder", user_of("plant@odin"): "pw-plant"}
    dictionary = tmp_path / "router.dict"
    dictionary.write_text("".join(f"{u}:{p}\n" for u, p in users.items()))
    acl = tmp_path / "acl.json"
    acl.write_text(json.dumps(access_control(RUN, {"plant@odin": [], "recorder": []})))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "usvcosim", "router", "--listen", endpoint, "--dictionary",
                             str(dictionary), "--user", "shore", "--password", "pw", "--acl", str(acl)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert f"router listening on {endpoint}" in line, (line, proc.stderr.read() if proc.poll() else "")
        yield endpoint, proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)


def test_the_router_joins_its_users_and_keeps_each_to_its_keys(router, tmp_path):
    endpoint, proc = router
    heard = in_spawned(_Target(endpoint, str(tmp_path), "pw-plant"), timeout_s=60)
    assert heard == [topics.done(RUN, "plant@odin")], heard  # its own key through, controller@odin's dropped
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=15)
    assert proc.returncode == 0 and "router stopped" in out, out


def test_a_wrong_password_is_refused_at_connect(router, tmp_path):
    endpoint, _ = router
    said = in_spawned(_Target(endpoint, str(tmp_path), "not-the-password"), timeout_s=60)
    assert isinstance(said, str) and said.startswith("refused"), said


class _Target:
    """A picklable target for in_spawned (the spawned process imports this module)."""

    def __init__(self, endpoint: str, folder: str, password: str):
        self.args = (endpoint, folder, password)

    def __call__(self, q) -> None:
        q.put(_exchange(self.args))


@pytest.mark.parametrize("args, needle", [
    ((), "give --listen ENDPOINT (or --config FILE)"),
    (("--listen", "tcp/nowhere"), "tcp/nowhere"),
    (("--config", "/nonexistent/router.json"), "--config /nonexistent/router.json: cannot read it as JSON"),
    (("--listen", "tcp/127.0.0.1:7447", "--user", "u"), "--user and --password go together"),
])
def test_a_mistake_on_its_command_line_is_refused(args, needle):
    refused(usvcosim("router", *args, timeout=30), needle)

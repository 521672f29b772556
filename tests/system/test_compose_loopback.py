"""The compose deployment, run on loopback without Docker: a bare Zenoh router (as the `zenoh`
container, no authentication), the runner and every service with the commands and environment of
`compose/docker-compose.yml`, each service started by hand. With the file's default `ZENOH_MODE=peer`
the services are peers outside the runner's mesh (it starts none of them): they find each other through
the router's gossip. That was off for every session, so the compose default never got past step 0
(colav named after the barrier timeout). `client` routes everything through the router. Either way
the run equals the same scenario in-process byte for byte. The services start first here, then the
runner, then the router (compose starts every container at once): everyone waits for the router, and the
services for the runner before they build anything, since their files go into the folder the runner
first checks is empty (it refused it, "not empty")."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from compose_file import interpolate, load_compose

from usvcosim.services.runtime.session import free_port

ROOT = Path(__file__).resolve().parents[2]
ROUTER = ROOT / "tests" / "reliability" / "zenoh_router.py"


@pytest.mark.parametrize("zenoh_mode", ["peer", "client"])
def test_the_compose_deployment_runs_on_loopback_and_equals_in_process(tmp_path, zenoh_mode):
    scenario = tmp_path / "short.toml"
    text = (ROOT / "scenarios" / "default.toml").read_text()
    assert "duration_s = 700.0" in text
    scenario.write_text(text.replace("duration_s = 700.0", "duration_s = 30.0"))
    doc = load_compose()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    compose_env = {"ZENOH_ENDPOINT": endpoint, "RUN_ID": f"compose-{uuid.uuid4().hex[:8]}",
                   "SCENARIO": str(scenario), "ZENOH_MODE": zenoh_mode}
    out = tmp_path / "out"

    def command(name: str) -> list[str]:
        args = [interpolate(a, compose_env) for a in doc["services"][name]["command"]]
        return [sys.executable, "-m", "usvcosim", *(a.replace("--out=/out", f"--out={out}") for a in args)]

    def environment(name: str) -> dict[str, str]:
        env = {k: interpolate(str(v), compose_env) for k, v in doc["services"][name]["environment"].items()}
        env["USVCOSIM_LISTEN_HOST"] = "127.0.0.1"  # loopback only (the containers listen on 0.0.0.0)
        return dict(os.environ, **env)

    procs: dict[str, subprocess.Popen] = {}
    router: subprocess.Popen | None = None
    try:
        for name in doc["services"]:  # compose starts them all at once: here the services first
            if name not in ("zenoh", "runner"):
                procs[name] = subprocess.Popen(command(name), env=environment(name), stdout=subprocess.PIPE,
                                               stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        procs["runner"] = subprocess.Popen([*command("runner"), "--no-plots"], env=environment("runner"),
                                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        # and the router last: every participant is up before it listens (they wait for it, up to
        # session.ROUTER_WAIT_S; the services failed with a ZError traceback, the runner exit 2)
        time.sleep(2.0)
        router = subprocess.Popen([sys.executable, str(ROUTER), endpoint], stdout=subprocess.PIPE, text=True)
        assert router.stdout is not None and router.stdout.readline().strip() == "up"
        _, err = procs["runner"].communicate(timeout=180)
        assert procs["runner"].returncode == 0, err
        for name, proc in procs.items():
            _, serr = proc.communicate(timeout=60)
            assert proc.returncode == 0 and "Traceback" not in serr, (name, serr)
    finally:
        for proc in (*procs.values(), *([router] if router is not None else [])):
            if proc.poll() is None:
                proc.kill()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["steps"] == 300
    assert all(s["external"] for s in summary["services"].values())
    reference = subprocess.run([sys.executable, "-m", "usvcosim", "run", str(scenario), "--in-process", "--quiet",
                                "--no-plots", "--out", str(tmp_path / "in-process")], capture_output=True, text=True,
                               timeout=180, cwd=tmp_path)
    assert reference.returncode == 0, reference.stderr
    assert (out / "timeseries.csv").read_bytes() == (tmp_path / "in-process" / "timeseries.csv").read_bytes()

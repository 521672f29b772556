"""A service kind from another installed package (tests/plugins/usvcosim-sonar: a package, an entry point,
its messages) takes part in the runs that name it under `[kinds.sonar]`, distributed and in-process alike:
its messages are decoded by every receiver and recorded, the router lets it put on its keys, and COLAV
reads its tracks (`colav.tracks_from = "sonar"`). A sonar that sees everything gives COLAV exactly what
traffic's noise-free sensed tracks do, so the run equals the default scenario byte for byte; one that
sees less changes what COLAV does. A kind that is not installed, and bad settings, are refused by their
key paths before anything starts."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from usvcosim.services.results.recording import read_messages
from usvcosim.services.results.timeseries import read_timeseries

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = ROOT / "tests" / "plugins" / "usvcosim-sonar"
DEFAULT = ROOT / "scenarios" / "default.toml"
SONAR = ["--set", "colav.tracks_from=\"sonar\""]


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict[str, str]:
    """The plug-in installed by pip into a folder of its own; the environment that sees it."""
    site = tmp_path_factory.mktemp("plugin") / "site"
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
                           str(PLUGIN)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")])))


def usvcosim(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvcosim", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)


#: The default scenario through its encounter with the ferry (CA mode from 74 s to 132 s) and well past it.
THROUGH_THE_FERRY = ("--set", "simulation.duration_s=250")


def run(env: dict[str, str], out: Path, *args: str) -> dict:
    proc = usvcosim(env, "run", str(DEFAULT), "--out", str(out), "--quiet", "--no-plots", *THROUGH_THE_FERRY, *args)
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "summary.json").read_text())


def contacts(out: Path) -> list[dict]:
    """The sonar's messages as recorded, without their wall-clock send times (two runs cannot share them)."""
    out_ = []
    for channel, m in read_messages(out / "recording.mcap"):
        if channel.topic.endswith("/sonar/_/contacts"):
            out_.append(data := json.loads(m.data))
            data["header"].pop("sent_ns")
    return out_


def test_a_plug_in_kind_runs_distributed_and_in_process_and_feeds_colav(installed, tmp_path):
    far = ["--set", "kinds.sonar.range_m=5000.0", "--run-id", "same", *SONAR]
    s_in = run(installed, tmp_path / "in", "--in-process", *far)
    s_dist = run(installed, tmp_path / "dist", *far)
    run(installed, tmp_path / "plain", "--in-process")  # the default scenario, traffic's tracks
    csv = {name: (tmp_path / name / "timeseries.csv").read_bytes() for name in ("in", "dist", "plain")}
    assert csv["in"] == csv["dist"] == csv["plain"]
    assert s_in["services"]["sonar"]["steps"] == s_dist["services"]["sonar"]["steps"] == s_in["steps"]

    # its own message type, recorded from the bus (distributed: decoded by the recorder's process)
    # and in-process alike, each contact where the formation and the obstacle truly were
    got = contacts(tmp_path / "dist")
    assert len(got) == s_dist["steps"] and got == contacts(tmp_path / "in")
    d = read_timeseries(tmp_path / "in" / "timeseries.csv")
    for k in (0, 1234, len(got) - 1):
        bn = (d["odin_north_m"][k] + d["frigg_north_m"][k]) / 2
        be = (d["odin_east_m"][k] + d["frigg_east_m"][k]) / 2
        want = {o: math.hypot(d[f"{o}_north_m"][k] - bn, d[f"{o}_east_m"][k] - be) for o in ("ferry", "buoy")}
        assert {c["name"]: c["range_m"] for c in got[k]["contacts"]} == pytest.approx(want, abs=1e-9)

    # a sonar that sees less: COLAV meets the ferry later, on what the sonar gives it
    near = run(installed, tmp_path / "near", "--in-process", "--set", "kinds.sonar.range_m=150.0", *SONAR)
    assert (tmp_path / "near" / "timeseries.csv").read_bytes() != csv["plain"]
    assert near["obstacles"]["ferry"]["ca_intervals_s"][0][0] > s_in["obstacles"]["ferry"]["ca_intervals_s"][0][0]


@pytest.mark.parametrize(("args", "needs_plugin", "said"), [
    (["--set", "kinds.sonar.range_m=-1.0"], True, "kinds.sonar.range_m: Input should be greater than 0"),
    (["--set", "kinds.sonar.depth_m=3.0"], True, "kinds.sonar.depth_m: Extra inputs are not permitted"),
    (["--set", "kinds.sonar.range_m=400.0"], False, "kinds.sonar: no service kind 'sonar' is installed"),
    (["--set", "kinds.plant.x=1"], True, "kinds.plant: plant is a built-in kind"),
    (SONAR, True, "colav.tracks_from: no service of this run publishes tracks as 'sonar'"),
], ids=["bad value", "unknown setting", "not installed", "built in", "no source"])
def test_a_plug_in_kind_named_wrongly_is_refused_before_anything_starts(installed, tmp_path, args, needs_plugin,
                                                                       said):
    env = installed if needs_plugin else dict(os.environ)
    proc = usvcosim(env, "run", str(DEFAULT), "--out", str(tmp_path / "run"), "--quiet", *args)
    assert proc.returncode == 2 and said in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "run").exists()

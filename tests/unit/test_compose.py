"""The compose deployment parses, and every container runs a real `usvcosim` invocation that the CLI
accepts, one per service of the default scenario, all on the same run id, router and scenario."""

from __future__ import annotations

from pathlib import Path

from compose_file import interpolate, load_compose

from usvcosim.cli import build_parser
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.kinds import service_instances

ROOT = Path(__file__).resolve().parents[2]


def test_compose_has_a_router_and_one_container_per_service():
    doc = load_compose()
    services = doc["services"]
    assert services["zenoh"]["image"].startswith("eclipse/zenoh:")
    assert "tcp/0.0.0.0:7447" in services["zenoh"]["command"]
    scenario = load_scenario(ROOT / "scenarios" / "default.toml")
    started = {}
    for name, svc in services.items():
        if name in ("zenoh", "runner"):
            continue
        args = build_parser().parse_args([interpolate(a) for a in svc["command"]])
        assert args.command == "service"
        for instance in args.name:  # a container may serve several (one process)
            assert instance not in started, instance
            started[instance] = args
        assert svc["depends_on"] == ["zenoh"] and svc["environment"]["USVCOSIM_LISTEN_HOST"] == "0.0.0.0"
    assert sorted(started) == sorted(service_instances(scenario))
    assert {a.run for a in started.values()} == {"compose-run"}
    assert {a.connect for a in started.values()} == {"tcp/zenoh:7447"}
    assert {a.scenario for a in started.values()} == {"/opt/usvcosim/scenarios/default.toml"}


def test_compose_runner_waits_for_every_external_service_on_the_same_router():
    runner = load_compose()["services"]["runner"]
    args = build_parser().parse_args([interpolate(a, {"RUN_ID": "trial-7"}) for a in runner["command"]])
    assert args.command == "run" and args.external == ["all"] and args.run_id == "trial-7"
    assert args.connect == "tcp/zenoh:7447" and args.out == "/out"
    assert runner["build"]["dockerfile"] == "Dockerfile"
    assert (ROOT / runner["build"]["context"].replace("..", ".") / "Dockerfile").exists()


def test_dockerfile_builds_the_fmus_from_source():
    text = (ROOT / "Dockerfile").read_text()
    assert "usvcosim build-fmus" in text and "COPY usvcosim" in text and "gcc" in text
    assert 'ENTRYPOINT ["usvcosim"]' in text

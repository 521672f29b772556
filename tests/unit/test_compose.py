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


def test_the_compose_file_is_written_from_the_definition_a_netns_run_starts_by(tmp_path, capsys):
    """compose/docker-compose.yml is `usvcosim compose`'s output for the default scenario, and a container per
    process of containers() (a netns run's processes, tests/system/test_netns.py checks their commands)."""
    from usvcosim.cli import main
    from usvcosim.services.runtime.containers import compose_file, containers

    scenario = load_scenario(ROOT / "scenarios" / "default.toml")
    assert (ROOT / "compose" / "docker-compose.yml").read_text() == compose_file(scenario)
    services = load_compose()["services"]
    assert [n for n in services if n not in ("zenoh", "runner")] == [c.name for c in containers(scenario)]
    assert main(["compose", "--output", str(ROOT / "compose" / "docker-compose.yml"), "--check"]) == 0
    stale = tmp_path / "compose.yml"
    stale.write_text(compose_file(scenario).replace("recorder", "recordr"))
    assert main(["compose", "--output", str(stale), "--check"]) == 1
    assert "out of date" in capsys.readouterr().out


def test_each_host_s_part_is_its_router_and_its_services_and_together_they_are_the_whole(tmp_path):
    import yaml

    from usvcosim.services.runtime.containers import compose_file

    scenario = load_scenario(ROOT / "scenarios" / "default.toml")
    whole = yaml.safe_load(compose_file(scenario))["services"]
    parts = {h: yaml.safe_load(compose_file(scenario, h))["services"] for h in ("shore", "odin", "frigg")}
    assert "runner" in parts["shore"] and "runner" not in parts["odin"]
    odin_router = parts["odin"]["zenoh"]["command"]
    assert odin_router[odin_router.index("-e") + 1].startswith("${SHORE_ENDPOINT:?")  # linked to the shore's
    assert "-e" not in parts["shore"]["zenoh"]["command"]
    assert set(parts["odin"]) == {"zenoh", "odin"}
    for svc in parts["odin"].values():  # a vessel's services join its own router
        assert "--connect=${ZENOH_ENDPOINT:-tcp/zenoh:7447}" in svc["command"] or svc is parts["odin"]["zenoh"]
    merged = {n: s for part in parts.values() for n, s in part.items() if n != "zenoh"}
    assert merged == {n: s for n, s in whole.items() if n != "zenoh"}


def test_a_host_the_scenario_does_not_have_is_refused(capsys):
    from usvcosim.cli import main

    assert main(["compose", "--host", "sonar"]) == 2
    assert "--host sonar: not a host of this scenario (shore, odin, frigg)" in capsys.readouterr().err

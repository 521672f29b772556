"""One definition of a deployment over hosts: which processes a run has, the host each goes to, and the
command and environment each starts with. Both deployments are made from it:

* `usvcosim compose` writes the compose file (compose/docker-compose.yml is the built-in default
  scenario's): a container per process, its command and environment from here, with Compose's
  `${VAR:-default}` where the site chooses (the router, the run id, the scenario);
* a netns run (services.runtime.hosts) starts each host's processes with the same command and
  environment, plus what the run's security adds (each service's credentials).

So the compose file is exercised by every netns run, and a change to how a service starts changes both.
`--host` gives one host's part (a computer of its own on each vessel: its router linked to the shore's,
its services clients of it), as a netns run places them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from usvcosim.contracts.errors import InputError
from usvcosim.contracts.scenario import Scenario
from usvcosim.services import kinds
from usvcosim.services.runtime.launcher import service_args
from usvcosim.services.runtime.netns import SHORE

#: The environment of every service process of a deployment over hosts, each container's and each netns
#: process's (its values the defaults; the
#: compose file lets `ZENOH_MODE` choose): each service a client of its host's router (hosts that do not
#: reach each other's services directly); where a site makes them peers, they listen on every interface.
ENVIRONMENT = {"USVCOSIM_ZENOH_MODE": "client", "USVCOSIM_LISTEN_HOST": "0.0.0.0"}
#: Which of ENVIRONMENT a compose site may choose, and by which variable.
SITE_CHOOSES = {"USVCOSIM_ZENOH_MODE": "ZENOH_MODE"}

ZENOH_IMAGE = "eclipse/zenoh:1.10.2"
ROUTER_PORT = 7447
#: Where the image has the built-in scenarios (Dockerfile).
IMAGE_SCENARIOS = "/opt/usvcosim/scenarios"


def host_of(instance: str) -> str:
    """The host a service runs on when the run has hosts of their own: its vessel's for an instance of one
    vessel (`kind@vessel`: its plant, controller, COLAV, a plug-in's sensor), else the shore."""
    return instance.partition("@")[2] or SHORE


def by_host(groups: tuple[tuple[str, ...], ...]) -> tuple[tuple[str, ...], ...]:
    """The process groups split so that each serves one host's services."""
    out: list[tuple[str, ...]] = []
    for g in groups:
        hosts: dict[str, list[str]] = {}
        for i in g:
            hosts.setdefault(host_of(i), []).append(i)
        out += [tuple(members) for members in hosts.values()]
    return tuple(out)


@dataclass(frozen=True)
class Container:
    """One process of the deployment: its name (the compose service), its host, the services it serves."""

    name: str
    host: str
    instances: tuple[str, ...]


def containers(scenario: Scenario, external: Sequence[str] = ()) -> list[Container]:
    """The processes of a run over hosts (kinds.process_groups, split so each serves one host), in the
    order they start. A vessel's only process is named after the vessel; any other after its kinds (and
    its vessel)."""
    groups = by_host(tuple(kinds.process_groups(scenario, external)))
    on_host: dict[str, int] = {}
    for g in groups:
        on_host[host_of(g[0])] = on_host.get(host_of(g[0]), 0) + 1
    out = []
    for g in groups:
        host = host_of(g[0])
        if host != SHORE and on_host[host] == 1:
            name = host
        else:
            name = "-".join(dict.fromkeys(kinds.split_instance(i)[0] for i in g))
            name = name if host == SHORE else f"{name}-{host}"
        out.append(Container(name, host, g))
    return out


def runner_args(scenario: str | Path, connect: str, run_id: str, out: str | Path) -> list[str]:
    """The runner of a deployment whose services start by themselves (every one external)."""
    return ["run", str(scenario), f"--out={out}", f"--connect={connect}", f"--run-id={run_id}", "--external=all",
            "--quiet"]


# --- the compose file --------------------------------------------------------------------------------------

HEADER = """\
# usvcosim across containers and hosts, written by `{command}` from the definition a netns
# run starts its processes by (services/runtime/containers.py): change that, not this file.
# {what}
# Configure with environment variables:
#   RUN_ID          the run id every participant joins (default compose-run)
#   SCENARIO        scenario file inside the containers (default: {scenario})
#   ZENOH_ENDPOINT  the router every participant connects to (default tcp/zenoh:{port})
#   ZENOH_MODE      client (default: every service a client of the router, as over hosts) or peer
#   OUT             host folder for the run's files (default ./out)
{run}# See docs/deployment.md for several hosts, and for real netem delay.
"""


def _q(value: str) -> str:
    """A YAML scalar: a JSON string is one (double-quoted, escaped)."""
    return json.dumps(value)


def _command(items: Sequence[str]) -> list[str]:
    """A `command:` as a block list, an item a line."""
    return ["    command:", *(f"      - {_q(i)}" for i in items)]


def compose_file(scenario: Scenario, host: str | None = None, scenario_path: str | None = None,
                 command: str = "usvcosim compose") -> str:
    """The compose file of `scenario`'s deployment: every host's processes on one Docker host (`host`
    None), or one host's part: the shore's (the router, the runner, the shore's processes) or a vessel's
    (a router of its own linked to the shore's router at SHORE_ENDPOINT, and the vessel's processes)."""
    hosts = [SHORE, *(v.name for v in scenario.vessels)]
    if host is not None and host not in hosts:
        raise InputError(f"--host {host}: not a host of this scenario ({', '.join(hosts)})")
    scenario_path = scenario_path or f"{IMAGE_SCENARIOS}/default.toml"
    endpoint = f"${{ZENOH_ENDPOINT:-tcp/zenoh:{ROUTER_PORT}}}"
    run_id, scen, out = "${RUN_ID:-compose-run}", f"${{SCENARIO:-{scenario_path}}}", "/out"
    mine = [c for c in containers(scenario) if host is None or c.host == host]
    what = {None: "Every host's processes on one Docker host, a router for all.",
            SHORE: "The shore's part: the router the vessels' routers link to, the runner, the shore's services."
            }.get(host, f"Host {host}'s part: a router of its own, linked to the shore's at SHORE_ENDPOINT, and "
                        f"{host}'s services, clients of it.")
    run = ("# Run on one host:   RUN_ID=trial-1 docker compose -f compose/docker-compose.yml up --build\n"
           if host is None else "#   SHORE_ENDPOINT  the shore's router (e.g. tcp/192.168.1.10:7447)\n"
           if host != SHORE else "")
    lines = [HEADER.format(command=command, what=what, scenario=scenario_path, port=ROUTER_PORT, run=run),
             "name: usvcosim" + ("" if host is None else f"-{host}"), "",
             "x-service: &service", "  image: usvcosim:latest", "  environment:"]
    for k, v in ENVIRONMENT.items():
        lines.append(f"    {k}: {_q(f'${{{SITE_CHOOSES[k]}:-{v}}}' if k in SITE_CHOOSES else v)}")
    lines += ["  volumes:", "    - ${OUT:-./out}:/out",
              "  # a realtime scenario's loop services take SCHED_FIFO (deployment.realtime_priority = \"auto\") only",
              "  # with this capability; without it they run normally and say so (lockstep runs never ask)",
              "  cap_add: [SYS_NICE]", "  depends_on:", "    - zenoh", '  restart: "no"', "", "services:"]
    router = ["-l", f"tcp/0.0.0.0:{ROUTER_PORT}", "--cfg", "scouting/multicast/enabled:false"]
    if host not in (None, SHORE):
        router += ["-e", "${SHORE_ENDPOINT:?the shore's router, e.g. tcp/192.168.1.10:7447}"]
    lines += ["  zenoh:", f"    image: {ZENOH_IMAGE}", *_command(router), "    ports:",
              f'      - "{ROUTER_PORT}:{ROUTER_PORT}"']
    if host in (None, SHORE):
        lines += ["", "  runner:", "    <<: *service", "    build:", "      context: ..",
                  "      dockerfile: Dockerfile", *_command(runner_args(scen, endpoint, run_id, out))]
    for c in mine:
        lines += ["", f"  {c.name}:", "    <<: *service",
                  *_command(service_args(c.instances, endpoint, run_id, scen, out))]
    return "\n".join(lines) + "\n"


def main(scenario: Scenario, output: Path | None, check: bool, host: str | None, scenario_path: str | None,
         command: str) -> int:
    """`usvcosim compose`: the file written to `output` (stdout without), or with `check` compared to it."""
    text = compose_file(scenario, host, scenario_path, command)
    if check:
        if output is None:
            raise InputError("--check needs --output FILE: the file to compare")
        if not output.exists() or output.read_text() != text:
            print(f"out of date: {output} (run: {command} --output {output})", flush=True)
            return 1
        print(f"{output} up to date")
        return 0
    if output is None:
        print(text, end="")
    else:
        output.write_text(text)
        print(output)
    return 0

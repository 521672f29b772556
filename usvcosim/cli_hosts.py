"""The `usvcosim` commands that place processes and hosts: `service` (services by hand, as the runner
starts them), `router` and `netns-host`. Only the standard library is imported here; each
command imports what it needs when it runs (usvcosim.cli: a Ctrl-C while those load is a message too)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def cmd_router(args: argparse.Namespace) -> int:
    from usvcosim.contracts.errors import UserError
    from usvcosim.services.runtime.router import main as router_main

    try:
        return router_main(args)
    except UserError as exc:
        print(f"usvcosim: error: {exc}", file=sys.stderr)
        return 2


def cmd_netns_host(args: argparse.Namespace) -> int:
    from usvcosim.contracts.errors import UserError
    from usvcosim.services.runtime.hosts import run_guest

    command = args.command_line[1:] if args.command_line[:1] == ["--"] else args.command_line
    try:
        return run_guest(Path(args.run), command)
    except UserError as exc:
        print(f"usvcosim: error: {exc}", file=sys.stderr)
        return 2


def _per_name(option: str, value: str | None, names: list[str]) -> list[str | None]:
    """A comma list with one entry per service name (--credentials, --listen), or nothing."""
    from usvcosim.contracts.errors import InputError
    if not value:
        return [None] * len(names)
    items = value.split(",")
    if len(items) != len(names):
        raise InputError(f"{option}: {len(items)} value(s) for {len(names)} service(s) ({', '.join(names)}): "
                         "give one per service, in the same order")
    return list(items)


def cmd_service(args: argparse.Namespace) -> int:
    from usvcosim.contracts.errors import InputError, UserError
    from usvcosim.contracts.scenario_file import load_scenario, scenario_digest
    from usvcosim.contracts.topics import check_run_id
    from usvcosim.services.kinds import build_core, check_group, owners
    from usvcosim.services.runtime import faults, priority
    from usvcosim.services.runtime.gate import gate_for
    from usvcosim.services.runtime.launcher import Bus
    from usvcosim.services.runtime.security import read_credentials
    from usvcosim.services.runtime.service import serve
    from usvcosim.services.runtime.session import check_endpoint

    names: list[str] = args.name
    try:
        scenario = load_scenario(args.scenario)  # TOML, or a run's scenario.json
        check_run_id(args.run)
        check_group(names, scenario)
        credentials = _per_name("--credentials", args.credentials, names)
        listen = _per_name("--listen", args.listen, names)
        for ep in (args.connect, *filter(None, listen), *(args.peers or "").split(",")):
            if ep:
                check_endpoint(ep)
        for c in filter(None, credentials):
            if not Path(c).is_file():
                raise InputError(f"--credentials {c}: no such file")
            read_credentials(c, peer=False)
    except UserError as exc:
        print(f"usvcosim: error: {exc}", file=sys.stderr)
        return 2
    try:
        warning = priority.take(scenario, names)  # before any session: Zenoh's threads inherit it
    except UserError as exc:
        print(f"usvcosim: error: {exc}", file=sys.stderr)
        return 2
    if warning:
        print(f"usvcosim: warning: {warning}", file=sys.stderr)
    out = Path(args.out)
    peers = tuple(p for p in (args.peers or "").split(",") if p)
    buses = [Bus(args.connect, Path(c) if c else None, lst, peers) for c, lst in zip(credentials, listen, strict=True)]
    return serve(names, buses, args.run, lambda name: build_core(name, scenario, args.run, out),
                 lambda core: gate_for(core, scenario), faults.from_environment, owners(scenario, args.run),
                 runner_wait_s=scenario.simulation.startup_timeout_s, scenario_digest=scenario_digest(scenario))

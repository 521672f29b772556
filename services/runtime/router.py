"""`usvcosim router`: a standalone Zenoh router with the project's authentication and access control, for a
shore station or a vessel computer.

    usvcosim router --config ROUTER.json            the file a run writes for each host (--netns)
    usvcosim router --listen tcp/0.0.0.0:7447 [--connect tcp/SHORE:7447] [--dictionary F --user U --password P]
                    [--acl ACL.json]

The config file (JSON): `listen` and `connect` (lists of endpoints), `auth` (usrpwd: `user`, `password` - what
it presents to the routers it connects to - and `dictionary_file`, whom it accepts) and `access_control` (Zenoh's
block: contracts of services.runtime.security), `patience_s` (how long a silent link is waited for:
session.router_config), `priority` (SCHED_FIFO for the router on a realtime run's path: a step above the
loop's processes, as their Zenoh threads are; 0 or none: normal scheduling). It prints the endpoints it
listens on once it does, and stops cleanly on SIGTERM or Ctrl-C (exit 0).
"""

from __future__ import annotations

import json
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from usvcosim.contracts.errors import InputError
from usvcosim.services.runtime import priority
from usvcosim.services.runtime.session import check_endpoint, configure_runtime, open_linked, router_config


def load_config(path: str | Path) -> dict[str, Any]:
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"--config {path}: cannot read it as JSON ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("listen"), list) or not doc["listen"]:
        raise InputError(f"--config {path}: expected a JSON object with a list \"listen\" of endpoints")
    return doc


def serve(doc: dict[str, Any], ready: threading.Event | None = None, stop: threading.Event | None = None) -> int:
    """Run the router of `doc` until SIGTERM / SIGINT (or `stop`, from a test's thread)."""
    listen = [check_endpoint(e) for e in doc["listen"]]
    connect = [check_endpoint(e) for e in doc.get("connect", [])]
    configure_runtime(trimmed=False)
    if (prio := int(doc.get("priority", 0))) and threading.current_thread() is threading.main_thread():
        try:  # a router on a realtime run's path: the loop's messages are not held behind its steps
            priority.apply(prio)
        except OSError as exc:
            print(f"usvcosim: router: SCHED_FIFO {prio} refused ({exc}); normal scheduling", flush=True)
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    with open_linked(router_config(listen, doc.get("auth"), doc.get("access_control"), connect,
                                   doc.get("patience_s"))):
        print(f"usvcosim: router listening on {', '.join(listen)}"
              + (f", linked to {', '.join(connect)}" if connect else ""), flush=True)
        if ready is not None:
            ready.set()
        stop.wait()
    print("usvcosim: router stopped", flush=True)
    return 0


def main(args: Any) -> int:
    doc: dict[str, Any] = load_config(args.config) if args.config else {"listen": args.listen or []}
    if args.listen and args.config:
        doc["listen"] = args.listen
    if args.connect:
        doc["connect"] = args.connect
    if args.dictionary or args.user:
        if not (args.user and args.password):
            raise InputError("--user and --password go together (what this router presents to those it connects to)")
        doc["auth"] = {k: v for k, v in (("user", args.user), ("password", args.password),
                                         ("dictionary_file", args.dictionary)) if v}
    if args.acl:
        try:
            doc["access_control"] = json.loads(Path(args.acl).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"--acl {args.acl}: cannot read it as JSON ({exc})") from None
    if not doc.get("listen"):
        raise InputError("give --listen ENDPOINT (or --config FILE)")
    sys.stdout.reconfigure(line_buffering=True)  # type: ignore[union-attr]
    return serve(doc)

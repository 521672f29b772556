"""Who may speak on a run's bus: per-run credentials (Zenoh usrpwd authentication) and the router's
access control, generated from the scenario's topology.

* Every session authenticates. The runner generates a user (the instance's key segment,
  `controller.odin`) and a random password per service instance, and one for itself. A session with
  no or wrong credentials is refused at connect - by the router and by every service's own listener.
* Two dictionaries: the router accepts every participant of the run (internal services and external
  ones, `--external`); the services' own listeners accept only the internal services. So the
  services link to each other directly (peer to peer, the fast path), and an external participant
  can only reach the run through the router.
* The router's access control (`access_control`, default deny): every participant may subscribe to
  the run; each may put only on the keys it owns (what its kind publishes, its own done / status /
  telemetry / liveliness); the router forwards. A put on a key not allowed is dropped by the router.

The secrets live in a private folder (0700, files 0600) that the runner removes at the end;
external participants get theirs in `<out>/credentials/<instance>.json` (0600). The trust boundary
is the operating-system user: a process of the same user can read the files (as it could read the
processes' memory); anyone else cannot connect.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from usvcosim.contracts import topics
from usvcosim.contracts.errors import InputError

RUNNER_USER = "runner"
#: Every message kind of Zenoh 1.x access control.
ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
                "declare_liveliness_subscriber", "liveliness_query")


@dataclass(frozen=True)
class Credential:
    user: str
    password: str


def _private_file(path: Path, text: str) -> Path:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    return path


def user_of(instance: str) -> str:
    return topics.instance_segment(instance)


def read_credentials(path: str | Path, peer: bool) -> dict[str, str]:
    """The usrpwd block of a session from a credential file: `user` and `password`, and a peer's
    `dictionary_file` (what its own listener checks). Both kinds of file work: an internal service's
    and an external participant's (which also names its instance, endpoint and mode: Zenoh refuses
    unknown fields in usrpwd, so only these are passed on). ValueError naming the file if it is not one."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"--credentials {path}: cannot read it as JSON ({exc})") from None
    if not isinstance(doc, dict) or not all(isinstance(doc.get(k), str) and doc[k] for k in ("user", "password")):
        raise InputError(f"--credentials {path}: expected a JSON object with a \"user\" and a \"password\" "
                         "(the file the runner wrote, <out>/credentials/<instance>.json)")
    keys = ("user", "password", "dictionary_file") if peer else ("user", "password")
    return {k: str(doc[k]) for k in keys if k in doc}


@dataclass
class BusSecurity:
    directory: Path
    credentials: dict[str, Credential]  # instance (and "runner") -> its credential
    external: tuple[str, ...]

    @classmethod
    def create(cls, directory: Path, instances: Iterable[str], external: Iterable[str]) -> BusSecurity:
        """Fresh credentials for every instance and the runner, written into `directory` (made 0700)."""
        directory.mkdir(parents=True, exist_ok=True)
        os.chmod(directory, 0o700)
        creds = {RUNNER_USER: Credential(RUNNER_USER, secrets.token_urlsafe(24))}
        creds.update({i: Credential(user_of(i), secrets.token_urlsafe(24)) for i in instances})
        sec = cls(directory, creds, tuple(sorted(external)))
        internal = [i for i in creds if i not in sec.external]
        _private_file(sec.internal_dictionary, "".join(f"{creds[i].user}:{creds[i].password}\n" for i in internal))
        _private_file(sec.router_dictionary, "".join(f"{c.user}:{c.password}\n" for c in creds.values()))
        return sec

    @property
    def internal_dictionary(self) -> Path:
        return self.directory / "internal.dict"

    @property
    def router_dictionary(self) -> Path:
        return self.directory / "router.dict"

    def dictionary(self, name: str, instances: Iterable[str]) -> Path:
        """A dictionary of these participants only (a host's router accepts those who join it there)."""
        return _private_file(self.directory / name, "".join(
            f"{self.credentials[i].user}:{self.credentials[i].password}\n" for i in instances))

    def service_file(self, instance: str) -> Path:
        """An internal service's credential file: its user and password, and the dictionary its own
        listener checks incoming links against."""
        c = self.credentials[instance]
        return _private_file(self.directory / f"{user_of(instance)}.json", json.dumps(
            {"user": c.user, "password": c.password, "dictionary_file": str(self.internal_dictionary)}))

    def external_file(self, out_dir: Path, instance: str, endpoint: str) -> Path:
        """What an external participant needs to join: endpoint, user, password (0600)."""
        folder = out_dir / "credentials"
        folder.mkdir(exist_ok=True)
        os.chmod(folder, 0o700)
        c = self.credentials[instance]
        return _private_file(folder / f"{user_of(instance)}.json", json.dumps(
            {"instance": instance, "endpoint": endpoint, "user": c.user, "password": c.password,
             "mode": "client"}, indent=2))

    def router_auth(self) -> dict[str, str]:
        c = self.credentials[RUNNER_USER]
        return {"user": c.user, "password": c.password, "dictionary_file": str(self.router_dictionary)}


def grants(run_id: str, owned: Mapping[str, list[str]]) -> dict[str, tuple[list[str], list[str]]]:
    """Per instance's user: the keys it may put on (what its kind publishes, its own done / status /
    telemetry / liveliness) and the ping key it answers on."""
    out = {}
    for instance, keys in owned.items():
        own = [*keys, topics.done(run_id, instance), topics.status(run_id, instance), topics.alive(run_id, instance),
               topics.telemetry(run_id, instance)]
        out[user_of(instance)] = (sorted(set(own)), [topics.ping(run_id, instance)])
    return out


def access_control(run_id: str, owned: Mapping[str, list[str]],
                   routers: Mapping[str, Mapping[str, list[str]]] | None = None,
                   trusted_users: Iterable[str] = (), trusted_interfaces: Iterable[str] = ()) -> dict[str, Any]:
    """A router's `access_control`: every participant may subscribe to the run and receive what the router
    forwards; each may put only on its own keys (`owned`: instance -> keys it publishes, to which its done,
    status, telemetry and liveliness keys are added). A run of several hosts (--netns) adds `routers` (a
    host router's user -> the instances behind it and their keys: it may put what they may),
    `trusted_users` (the runner, when it is a client of the router: everything on the run) and
    `trusted_interfaces` (a vessel's router: what reaches it over its link to the shore, checked there)."""
    run = f"{topics.PREFIX}/{run_id}/**"
    rules: list[dict[str, Any]] = [
        {"id": "forward", "permission": "allow", "flows": ["egress"], "messages": list(ALL_MESSAGES),
         "key_exprs": [run]},
        {"id": "listen", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"], "key_exprs": [run]},
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    per_user = grants(run_id, owned)
    for router, behind in (routers or {}).items():
        g = grants(run_id, behind)
        per_user[router] = (sorted({k for own, _ in g.values() for k in own}),
                            sorted({k for _, ping in g.values() for k in ping}))
    for user, (own, pings) in per_user.items():
        rules.append({"id": f"own:{user}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put", "delete", "liveliness_token"], "key_exprs": own})
        rules.append({"id": f"ping:{user}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["declare_queryable", "reply"], "key_exprs": pings})
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"rules": ["forward", "listen", f"own:{user}", f"ping:{user}"], "subjects": [user]})
    trusted_users, trusted_interfaces = list(trusted_users), list(trusted_interfaces)
    if trusted_users or trusted_interfaces:
        rules.append({"id": "trusted", "permission": "allow", "flows": ["ingress", "egress"],
                      "messages": list(ALL_MESSAGES), "key_exprs": [run]})
        for i, user in enumerate(trusted_users):
            subjects.append({"id": f"trusted-user-{i}", "usernames": [user]})
            policies.append({"rules": ["trusted"], "subjects": [f"trusted-user-{i}"]})
        for i, interface in enumerate(trusted_interfaces):
            subjects.append({"id": f"trusted-link-{i}", "interfaces": [interface]})
            policies.append({"rules": ["trusted"], "subjects": [f"trusted-link-{i}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}

"""The plan of a run on hosts of their own (services.runtime.netns, preflight.by_host), without making
any namespace: names the kernel takes, one address per host, each service on its vessel's host, and a
clear refusal where namespaces cannot be made."""

from __future__ import annotations

import pytest

from usvcosim.contracts.errors import InputError
from usvcosim.services.runtime import netns
from usvcosim.services.runtime.containers import by_host, host_of

IFNAMSIZ = 15  # the longest interface name Linux takes


def test_a_plan_names_every_host_with_names_the_kernel_takes(tmp_path):
    t = netns.Topology.plan("default-0123abcd", ["odin", "frigg", "a-vessel-with-a-long-name"], {"odin": 500})
    assert list(t.hosts) == ["shore", "odin", "frigg", "a-vessel-with-a-long-name"]
    assert len({h.address for h in t.hosts.values()}) == 4
    assert all(h.address.startswith(netns.SUBNET + ".") for h in t.hosts.values())
    for h in t.hosts.values():
        assert len(h.veth) <= IFNAMSIZ and len(h.port) <= IFNAMSIZ, h
    assert len(set(t.namespaces())) == 5
    assert netns.Topology.load(t.save(tmp_path / "t.json")) == t
    # another run on the same machine gets other names
    other = netns.Topology.plan("default-4567ef01", ["odin", "frigg"])
    assert not set(other.namespaces()) & set(t.namespaces())
    assert t.prefix("odin") == ["ip", "netns", "exec", t.hosts["odin"].namespace]


def test_each_service_runs_on_its_vessels_host_and_a_process_serves_one_host():
    assert host_of("plant@odin") == "odin" and host_of("colav@frigg") == "frigg"
    assert host_of("recorder") == "shore" and host_of("colav") == "shore" and host_of("traffic") == "shore"
    groups = (("controller@odin", "plant@odin", "controller@frigg", "plant@frigg"), ("traffic", "colav", "recorder"))
    assert by_host(groups) == (("controller@odin", "plant@odin"), ("controller@frigg", "plant@frigg"),
                               ("traffic", "colav", "recorder"))


def test_without_root_the_run_is_refused_saying_so(monkeypatch):
    monkeypatch.setattr(netns.os, "geteuid", lambda: 1000)
    monkeypatch.setattr(netns.shutil, "which", lambda name: f"/usr/sbin/{name}")
    with pytest.raises(InputError, match="--netns needs root"):
        netns.check()


def test_without_iproute2_the_run_is_refused_saying_so(monkeypatch):
    monkeypatch.setattr(netns.shutil, "which", lambda name: None)
    with pytest.raises(InputError, match="--netns needs iproute2"):
        netns.check()


def test_a_guest_host_s_names_fit_linux_and_belong_to_the_run():
    """`usvcosim netns-host`: interface names of at most 15 characters, a namespace with the run's stem (so the
    run's `destroy` removes it with its own hosts), an address on the run's LAN above the vessels'."""
    t = netns.Topology.plan("a-run", ["odin", "frigg"])
    names = set()
    for n in range(netns.GUEST_MAX):
        h = netns.guest_host(t, n)
        assert len(h.veth) <= 15 and len(h.port) <= 15 and h.namespace.startswith(f"{t.tag}-g")
        assert h.address.startswith(f"{netns.SUBNET}.") and len(t.hosts) < int(h.address.rsplit(".")[1]) <= 254
        names |= {h.namespace, h.veth, h.port}
    assert len(names) == 3 * netns.GUEST_MAX and not names & {x for v in t.hosts.values() for x in (v.veth, v.port)}
    assert t.lan == f"{t.tag}-lan"

"""Link emulation: which messages cross which link, and the deterministic lockstep draws."""

from __future__ import annotations

from pathlib import Path

import pytest

from usvcosim.contracts import topics
from usvcosim.contracts.scenario import Link
from usvcosim.contracts.scenario_file import load_scenario
from usvcosim.services.kinds import link_names as _link_names
from usvcosim.services.runtime.links import KeyChannel, LinkPolicy, uniform

ROOT = Path(__file__).resolve().parents[2]

SC = load_scenario(ROOT / "scenarios" / "thesis" / "give-way.toml",
                   ['formation.placement="per-vessel"', 'colav.placement="per-vessel"'])
FRIGG = topics.state("r", "frigg")


def link_names(receiver: str, key: str, scenario) -> tuple[str, ...]:
    return _link_names(receiver, topics.parse(key), scenario)


def test_link_assignment():
    r = "r"
    assert link_names("controller@odin", topics.state(r, "odin"), SC) == ("nav",)
    assert link_names("controller@odin", topics.state(r, "frigg"), SC) == ("radio",)
    assert link_names("colav@frigg", topics.state(r, "odin"), SC) == ("radio",)
    assert link_names("plant", topics.command(r, "odin"), SC) == ("actuator",)
    assert link_names("colav@odin", topics.tracks(r), SC) == ("sensor",)  # Odin senses the traffic
    assert link_names("colav@frigg", topics.tracks(r), SC) == ("sensor", "radio")  # relayed to Frigg
    assert link_names("controller@frigg", topics.colav(r, "frigg"), SC) == ("colav",)
    assert link_names("recorder", topics.state(r, "odin"), SC) == ()
    assert link_names("controller", topics.state(r, "frigg"), SC) == ("nav",)  # central: all fresh


def test_draws_are_deterministic_and_uniform():
    assert uniform(1, 2, 3) == uniform(1, 2, 3) != uniform(1, 2, 4)
    draws = [uniform(7, i) for i in range(20000)]
    assert abs(sum(draws) / len(draws) - 0.5) < 0.01 and 0.0 <= min(draws) and max(draws) < 1.0


def test_a_one_second_delay_is_exactly_ten_steps():
    ch = KeyChannel([(1, Link(delay_s=1.0))], 0, "usvcosim/r/plant/frigg/state", 0.1)
    assert [ch.delivered_stamp(k) for k in range(12)] == [0] * 11 + [1]
    assert all(ch.delivered_stamp(k) == k - 10 for k in range(10, 500))


def test_losses_follow_the_seed_and_the_probability():
    def lost(seed, run="r1"):
        ch = KeyChannel([(1, Link(loss=0.2))], seed, topics.state(run, "frigg"), 0.1)
        return [ch.arrival(s) is None for s in range(1, 20001)]
    a, b, c = lost(0), lost(0, run="another-run"), lost(1)
    assert a == b and a != c  # the seed decides, not the run id
    assert sum(a) / len(a) == pytest.approx(0.2, abs=0.01)
    ch = KeyChannel([(1, Link(loss=0.2))], 0, topics.state("r", "frigg"), 0.1)
    for k in range(1, 300):  # a lost stamp is replaced by the newest delivered before it
        s = ch.delivered_stamp(k)
        assert s <= k and (s == k) == (ch.arrival(k) is not None)


def test_gilbert_losses_come_in_bursts():
    ch = KeyChannel([(1, Link(loss=0.2, loss_model="gilbert", burst_length=5.0))], 0, topics.state("r", "frigg"), 0.1)
    lost = [ch.arrival(s) is None for s in range(1, 50001)]
    bursts, run = [], 0
    for x in lost + [False]:
        if x:
            run += 1
        elif run:
            bursts.append(run)
            run = 0
    assert sum(lost) / len(lost) == pytest.approx(0.2, abs=0.02)
    assert sum(bursts) / len(bursts) == pytest.approx(5.0, rel=0.15)


def test_jitter_without_reordering_never_goes_back_with_reordering_may():
    calm = KeyChannel([(1, Link(delay_s=0.5, jitter_s=0.5, jitter_distribution="exponential"))], 3, FRIGG, 0.1)
    got = [calm.delivered_stamp(k) for k in range(2000)]
    assert all(b >= a for a, b in zip(got, got[1:], strict=False))
    wild = KeyChannel([(1, Link(delay_s=0.5, jitter_s=0.5, jitter_distribution="exponential", reorder=True))],
                      3, topics.state("r", "frigg"), 0.1)
    arrivals = [wild.arrival(s) for s in range(1, 2000)]
    assert any(b < a for a, b in zip(arrivals, arrivals[1:], strict=False))


def test_rate_limit_sends_every_nth_stamp():
    ch = KeyChannel([(1, Link(rate_hz=2.0))], 0, topics.state("r", "frigg"), 0.1)  # every 5 steps
    assert [ch.delivered_stamp(k) for k in range(12)] == [0, 0, 0, 0, 0, 5, 5, 5, 5, 5, 10, 10]
    assert ch.stats.dropped == 0


def test_policy_records_ages():
    sc = load_scenario(ROOT / "scenarios" / "thesis" / "give-way.toml",
                       ["links.radio.delay_s=1.0", 'formation.placement="per-vessel"'])
    pol = LinkPolicy(sc, "controller@odin")
    key = topics.state("r", "frigg")
    for k in range(50):
        pol.record(key, k, pol.stamp(key, k))
    st = pol.samples()["radio"]
    assert st.latencies_ms[-1] == 1000.0 and st.latencies_ms[:11] == [100.0 * k for k in range(11)]
    assert pol.stamp(topics.state("r", "odin"), 30) == 30  # own state: nav, not configured

"""Campaign files: what runs they expand to (sources x grid points x repeats, seeds, overrides), the
built-in suites, Imazu's geometry against an independent straight-line CPA, and bad input named by
its key path before anything runs."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from usvcosim.contracts.campaign import CampaignError, Imazu, validate_campaign
from usvcosim.services.studies.expand import CampaignInputError, expand, load_campaign
from usvcosim.services.studies.imazu import SITUATIONS, situations

ROOT = Path(__file__).resolve().parents[2]


def campaign(tmp_path: Path, text: str) -> tuple:
    path = tmp_path / "c.toml"
    path.write_text(text)
    return load_campaign(path)


def test_sources_times_grid_points_times_repeats_with_seeds_and_overrides(tmp_path):
    c, where = campaign(tmp_path, """
name = "grid"
set = ["colav.t_ca_s = 30.0"]
[[cases]]
name = "a"
scenario = "default"
[[cases]]
name = "b"
scenario = "thesis/head-on"
set = ["simulation.seed = 100"]
[[sweep]]
grid = { "links.radio.delay_s" = [0.0, 0.5], "colav.alpha_o_deg" = [20.0, 25.0, 30.0] }
repeat = 2
""")
    runs = expand(c, where)
    assert len(runs) == 2 * 2 * 3 * 2
    assert len({r.name for r in runs}) == len(runs)
    for r in runs:
        sc = r.scenario()
        assert sc.colav.t_ca_s == 30.0 and sc.output.mcap is False and sc.output.plots is False
        assert sc.output.live is False
        assert sc.links["radio"].delay_s == r.params["param.links.radio.delay_s"]
        assert sc.colav.alpha_o_deg == r.params["param.colav.alpha_o_deg"]
        repeat = int(r.name.rsplit("__r", 1)[1])
        assert sc.simulation.seed == (100 if r.source == "b" else 0) + repeat == r.params["seed"]
    assert [r.index for r in runs] == list(range(len(runs)))


def test_a_base_scenario_s_live_view_is_not_started_by_every_run(tmp_path):
    base = tmp_path / "live.toml"
    base.write_text((ROOT / "scenarios" / "thesis" / "head-on.toml").read_text() + "\n[output]\nlive = true\n")
    c, where = campaign(tmp_path, f'name = "l"\nbase = "{base}"\n[[sweep]]\ngrid = {{ "simulation.seed" = [1, 2] }}\n')
    assert [r.scenario().output.live for r in expand(c, where)] == [False, False]


def test_the_generators_and_the_built_in_suites_expand(tmp_path):
    c, where = campaign(tmp_path, "[encounters]\ncount = 5\nseed = 3\n[imazu]\ncases = [1, 5, 22]\n")
    runs = expand(c, where)
    assert [r.kind for r in runs] == ["encounter"] * 5 + ["imazu"] * 3
    assert runs[0].info["t0.drawn_role"] in ("head-on", "give-way", "stand-on", "overtaking", "overtaken")
    assert [len(r.scenario().obstacles) for r in runs[5:]] == [1, 2, 3]
    imazu, where = load_campaign("imazu")
    assert len(expand(imazu, where)) == 22
    thesis, where = load_campaign("thesis")
    names = [r.name for r in expand(thesis, where)]
    assert names == ["ideal-static", "static", "give-way", "head-on", "overtaking", "stand-on", "give-way-delta"]


@pytest.mark.parametrize("n", sorted(SITUATIONS))
def test_every_imazu_target_meets_the_barycenter_at_tcpa(n):
    """Independent oracle: straight lines from the scenario's start states; the barycenter sails north at
    the own speed from between the hulls."""
    p = Imazu()
    (enc,) = [e for e in situations(p) if e.index == n]
    sc = enc.scenario()
    assert len(sc.obstacles) == len(SITUATIONS[n])
    bary = np.mean([[v.north_m, v.east_m] for v in sc.vessels], axis=0)
    assert bary == pytest.approx([0.0, 0.0])
    t = p.tcpa_s
    for o, (course, mark) in zip(sc.obstacles, SITUATIONS[n], strict=True):
        assert o.course_deg == pytest.approx(course % 360.0)
        assert o.speed_mps == (p.slow_speed_mps if mark else p.target_speed_mps)
        c = math.radians(o.course_deg)
        at = (o.north_m + o.speed_mps * math.cos(c) * t, o.east_m + o.speed_mps * math.sin(c) * t)
        assert at == pytest.approx((p.own_speed_mps * t, 0.0), abs=1e-2)
    assert sc.simulation.duration_s == pytest.approx(p.tcpa_s + p.after_cpa_s)


def test_imazus_first_four_are_the_four_basic_encounters():
    roles = [e.targets[0].role for e in situations(Imazu(cases=[1, 2, 3, 4]))]
    assert roles == ["head-on", "give-way", "overtaking", "stand-on"]


@pytest.mark.parametrize(("text", "match"), [
    ("[encounters]\ncuont = 3\n", r"encounters\.cuont"),
    ("[imazu]\ncases = [0, 23]\n", r"imazu\.cases"),
    ("[[sweep]]\ngrid = { \"colav.alpha_o_deg\" = [] }\n", r"sweep\[0\]\.grid"),
    ("[scores]\nsafe_range_m = 10.0\n", r"collision_range_m < near_miss_range_m < safe_range_m"),
    ("mode = \"cluster\"\n", r"mode"),
    ("[[cases]]\nname = \"a\"\nscenario = \"default\"\n[[cases]]\nname = \"a\"\nscenario = \"default\"\n",
     r"(?m)^  cases\[1\]\.name: 'a' is cases\[0\]'s name already"),  # the line starts with the key
])
def test_a_bad_campaign_file_names_the_key(tmp_path, text, match):
    with pytest.raises(CampaignError, match=match):
        campaign(tmp_path, text)


@pytest.mark.parametrize(("text", "match"), [
    ("[[cases]]\nname = \"x\"\nscenario = \"nowhere\"\n", r"cases\[0\]\.scenario: scenario 'nowhere' not found"),
    ("[[sweep]]\ngrid = { \"colav.alpha_o_deg\" = [95.0] }\n",
     r"run default__colav\.alpha_o_deg=95\.0: colav\.alpha_o_deg"),
    ("set = [\"vessels[7].east_m = 1.0\"]\n", r"set\[0\]: vessels\[7\]\.east_m: no such key path"),
    ("[[cases]]\nname = \"x\"\nscenario = \"default\"\nset = [\"plant.fmu = 'missing.fmu'\"]\n", r"run x: plant"),
])
def test_a_bad_run_is_named_before_anything_runs(tmp_path, text, match):
    c, where = campaign(tmp_path, text)
    with pytest.raises(CampaignInputError, match=match):
        expand(c, where)


def test_the_built_in_campaign_files_are_valid_toml_of_the_contract():
    folder = Path(__file__).resolve().parents[2] / "scenarios" / "campaigns"
    for path in folder.glob("*.toml"):
        validate_campaign(tomllib.loads(path.read_text()), str(path))

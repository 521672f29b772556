"""A user's mistake is a message and exit 2, before anything starts, never a traceback: FMUs that cannot
be a plant, and latency studies given what cannot be swept."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
from commands import nothing_started, refused, usvcosim
from conftest import rewrite_model_description

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "autopilot-step.toml"
SHORT = ("--set", "simulation.duration_s=2")


# --- FMUs --------------------------------------------------------------------------------------------

def _edit_zip(src: str, dst: Path, drop: str | None = None, garbage_binary: bool = False) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if drop and item.filename.startswith(drop):
                continue
            data = zin.read(item.filename)
            if garbage_binary and item.filename.endswith(".so"):
                data = b"\x7fELF garbage"
            zout.writestr(item, data)
    return dst


@pytest.fixture(scope="module")
def broken_fmus(base_fmu, tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fmus")
    return {
        "no binary": _edit_zip(base_fmu, d / "nobin.fmu", drop="binaries/"),
        "garbage binary": _edit_zip(base_fmu, d / "garbage.fmu", garbage_binary=True),
        "identifier": rewrite_model_description(base_fmu, d / "ident.fmu", lambda x: x.replace(
            'modelIdentifier="odin_frigg_3dof"', 'modelIdentifier="other_model"')),
        "fmi4": rewrite_model_description(base_fmu, d / "fmi4.fmu", lambda x: x.replace(
            'fmiVersion="2.0"', 'fmiVersion="4.0"')),
    }


@pytest.mark.parametrize("which, named", [
    ("no binary", "no binary for this platform"),
    ("garbage binary", "does not load"),
    ("identifier", "binaries/linux64/other_model.so is missing"),
    ("fmi4", "FMI 4.0 is not supported (FMI 1.0, 2.0 and 3.0 are)"),
])
def test_a_broken_fmu_is_refused_by_validate_fmu_and_by_run(broken_fmus, tmp_path, which, named):
    fmu = str(broken_fmus[which])
    refused(usvcosim("validate-fmu", fmu), named)
    for extra in ((), ("--in-process",)):
        out = tmp_path / f"out{len(extra)}"
        refused(usvcosim("run", str(SCENARIO), "--out", str(out), "--set", f'plant.fmu="{fmu}"', *extra), named)
        nothing_started(out)


def test_an_unknown_plant_parameter_is_named_by_validate_and_run(tmp_path):
    refused(usvcosim("validate", str(SCENARIO), "--set", "plant.parameters.warp_drive=1"),
            "plant.parameters.warp_drive")
    refused(usvcosim("run", str(SCENARIO), "--out", str(tmp_path / "o"), "--set", "plant.parameters.warp_drive=1"),
            "plant.parameters.warp_drive")


@pytest.mark.parametrize("extra", [(), ("--in-process",)], ids=["distributed", "in-process"])
def test_a_non_finite_state_is_reported_with_the_fmus_first_word_on_it(tmp_path, extra):
    """Positive quadratic damping blows the surge up: the reason quotes the FMU's own message about it,
    not what it said to the calls after."""
    proc = usvcosim("run", str(SCENARIO), "--out", str(tmp_path), "--quiet", "--no-plots",
                    "--set", "plant.parameters.X_uu=1e6", *extra)
    assert proc.returncode == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    reason = summary["failure"]["reason"]
    assert "state became non-finite at t=" in reason and "outside step mode" not in reason
    # named in both modes (in-process it was "in-process failed"), the core's own summary failed with it
    assert summary["failure"]["service"] in ("plant@odin", "plant@frigg")
    assert summary["services"][summary["failure"]["service"]]["state"] == "failed"
    assert f"{summary['failure']['service']} failed: FmuError" in proc.stderr


@pytest.mark.parametrize("delays", ["0,abc", ","])
def test_a_latency_study_with_bad_delays_names_them(tmp_path, delays):
    out = tmp_path / "study"
    refused(usvcosim("study", "latency", str(SCENARIO), "--link", "radio", "--delays", delays, "--out", str(out)),
            "--delays")
    assert not out.exists()


@pytest.mark.parametrize(("option", "named"), [
    (["--delays=-1,2"], "links.radio.delay_s: Input should be greater than or equal to 0"),
    (["--delays", "0,nan"], "links.radio.delay_s: Input should be a finite number"),
    (["--delays", "0", "--loss", "2"], "links.radio.loss: Input should be less than 1"),
    (["--delays", "0", "--jitter=-0.5"], "links.radio.jitter_s: Input should be greater than or equal to 0"),
    (["--delays", "0", "--workers", "0"], "--workers: need at least 1"),
])
def test_a_latency_study_out_of_range_is_refused_before_it_starts(tmp_path, option, named):
    """A delay, jitter or loss the link contract refuses is named before the cluster starts (it was a
    traceback from inside the campaign, exit 1)."""
    out = tmp_path / "study"
    refused(usvcosim("study", "latency", str(SCENARIO), "--link", "radio", *option, "--out", str(out)), named)
    assert not out.exists()


def test_a_latency_study_with_a_bad_set_names_the_key(tmp_path):
    out = tmp_path / "study"
    refused(usvcosim("study", "latency", str(SCENARIO), "--link", "radio", "--delays", "0", "--out", str(out),
                     "--set", "simulation.duration_s=-1"), "simulation.duration_s: Input should be greater than 0")
    assert not out.exists()

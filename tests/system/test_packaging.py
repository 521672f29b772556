"""A non-editable install puts one package, `usvcosim`, into site-packages (never `services`,
`contracts` or `fmus`), with the C sources, the schemas and the built-in scenarios inside, and both
`usvcosim` and `python -m usvcosim` work from it."""

from __future__ import annotations

import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def source_copy(dst: Path) -> Path:
    """What an sdist holds (the links in usvcosim/ kept as links), so the build leaves the checkout alone."""
    skip = shutil.ignore_patterns("__pycache__", "build", "*.egg-info")
    for name in ("usvcosim", "contracts", "services", "fmus", "scenarios"):
        shutil.copytree(ROOT / name, dst / name, symlinks=True, ignore=skip)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, dst / name)
    return dst


def test_the_wheel_installs_one_package_that_runs(tmp_path):
    src = source_copy(tmp_path / "src")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(tmp_path), str(src)], check=True, capture_output=True, timeout=300)
    [wheel] = tmp_path.glob("usvcosim-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"usvcosim", wheel.name.split("-py3")[0] + ".dist-info"}
    for part in ("usvcosim/fmus/src/model.c", "usvcosim/contracts/schemas/RunSummary.json",
                 "usvcosim/scenarios/default.toml", "usvcosim/scenarios/thesis/give-way.toml",
                 "usvcosim/services/runtime/runner.py", "usvcosim/__main__.py"):
        assert part in names, part
    # an environment that sees the dependencies but gets usvcosim from the wheel only
    env_dir = tmp_path / "venv"
    venv.create(env_dir, system_site_packages=True, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True, capture_output=True,
                   timeout=300)
    where = subprocess.run([py, "-c", "import usvcosim; print(usvcosim.__file__)"], capture_output=True, text=True,
                           cwd=tmp_path, check=True).stdout
    assert str(env_dir) in where
    scenario = env_dir / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages" / \
        "usvcosim" / "scenarios" / "thesis" / "give-way.toml"
    for cmd in ([py, "-m", "usvcosim", "validate", str(scenario)], [env_dir / "bin" / "usvcosim", "validate",
                                                                      str(scenario)]):
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120)
        assert proc.returncode == 0 and "valid (2 vessels" in proc.stdout, proc.stderr

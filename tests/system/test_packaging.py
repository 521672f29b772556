"""The path PyPI takes: the sdist holds the repository (sources, tests, deployment, docs), the wheel built
from that sdist puts one package, `usvcosim`, into site-packages (never `services`, `contracts` or
`fmus`) with the C sources, the schemas and the built-in scenarios inside; both `usvcosim` and
`python -m usvcosim` work from it; the FMUs it builds go to the user's cache, not into site-packages,
and `pip uninstall` leaves nothing of it behind."""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import tarfile
import venv
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TRACKED = ("usvcosim", "contracts", "services", "fmus", "scenarios", "tests", "benchmarks", "compose", "docs", ".ci")


def source_copy(dst: Path) -> Path:
    """The checkout's files (the links in usvcosim/ kept as links), so the build leaves the checkout alone."""
    skip = shutil.ignore_patterns("__pycache__", "build", "*.egg-info", "*.fmu", "*.fmu.sha256")
    for name in TRACKED:
        shutil.copytree(ROOT / name, dst / name, symlinks=True, ignore=skip)
    for name in ("pyproject.toml", "README.md", "LICENSE", "CHANGELOG.md", "CONTRIBUTING.md", "MANIFEST.in",
                 "Dockerfile"):
        shutil.copy(ROOT / name, dst / name)
    return dst


def run(*cmd: object, **kw: object) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=600, **kw)  # type: ignore[call-overload]
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))}:\n{proc.stdout}\n{proc.stderr}"
    return proc


def test_sdist_then_wheel_installs_one_package_that_runs(tmp_path):
    src = source_copy(tmp_path / "src")
    run(sys.executable, "-m", "build", "--sdist", "--outdir", tmp_path / "dist", src)
    [sdist] = (tmp_path / "dist").glob("usvcosim-*.tar.gz")
    with tarfile.open(sdist) as tar:
        members = {m.name.split("/", 1)[1] for m in tar.getmembers() if "/" in m.name}
    for part in ("LICENSE", "Dockerfile", "compose/docker-compose.yml", "tests/conftest.py",
                 "tests/system/test_packaging.py", "benchmarks/bench_peers.py", "docs/ARCHITECTURE.md",
                 "fmus/src/model.c", "scenarios/default.toml", "usvcosim/cli.py"):
        assert part in members, part
    assert not [m for m in members if m.endswith((".fmu", ".so", ".pyc"))]

    # the wheel from the sdist, as pip does for an sdist on PyPI
    run(sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", tmp_path / "dist", sdist)
    [wheel] = (tmp_path / "dist").glob("usvcosim-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"usvcosim", wheel.name.split("-py3")[0] + ".dist-info"}
    for part in ("usvcosim/fmus/src/model.c", "usvcosim/contracts/schemas/RunSummary.json",
                 "usvcosim/scenarios/default.toml", "usvcosim/scenarios/thesis/give-way.toml",
                 "usvcosim/services/runtime/runner.py", "usvcosim/__main__.py"):
        assert part in names, part
    assert any(n.endswith("dist-info/licenses/LICENSE") for n in names)

    # a fresh venv that sees this environment's dependencies (a path line: their .pth files, among them
    # an editable usvcosim's finder, are not run) but gets usvcosim from the wheel only
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    purelib = Path(run(py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])").stdout.strip())
    (purelib / "dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    run(py, "-m", "pip", "install", "-q", "--no-deps", wheel)
    where = run(py, "-c", "import usvcosim; print(usvcosim.__file__)", cwd=tmp_path).stdout
    assert str(env_dir) in where
    scenario = purelib / "usvcosim" / "scenarios" / "thesis" / "give-way.toml"
    cache = tmp_path / "cache"
    env = {"PATH": f"{env_dir / 'bin'}:{os.environ['PATH']}", "HOME": str(tmp_path), "XDG_CACHE_HOME": str(cache)}
    for cmd in ([py, "-m", "usvcosim", "validate", scenario], [env_dir / "bin" / "usvcosim", "validate", scenario]):
        proc = run(*cmd, cwd=tmp_path, env=env)
        assert "valid (2 vessels" in proc.stdout, proc.stderr
    # validate built the built-in FMU: into the user's cache, not into the installed package
    assert list((cache / "usvcosim" / "fmus").glob("*/odin-frigg-3dof-fmi2.fmu"))
    assert not list((purelib / "usvcosim").rglob("*.fmu"))
    run(py, "-m", "pip", "uninstall", "-y", "-q", "usvcosim")
    assert not (purelib / "usvcosim").exists()

"""The compose file as the tests read it: parsed, with Compose's ${VAR:-default} interpolation."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def interpolate(value: str, env: dict[str, str] | None = None) -> str:
    """Compose's ${VAR:-default} interpolation."""
    env = env or {}
    return re.sub(r"\$\{(\w+):-([^}]*)\}", lambda m: env.get(m.group(1), m.group(2)), value)


def load_compose() -> dict:
    return yaml.safe_load((ROOT / "compose" / "docker-compose.yml").read_text())


def container_command(svc: dict, env: dict[str, str], out: str) -> list[str]:
    """A container's `usvcosim` arguments as they run: interpolated with `env`, the output volume at `out`."""
    return [interpolate(a, env).replace("--out=/out", f"--out={out}") for a in svc["command"]]


def container_environment(svc: dict, env: dict[str, str]) -> dict[str, str]:
    return {k: interpolate(str(v), env) for k, v in svc["environment"].items()}

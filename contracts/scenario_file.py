"""Reading a scenario file and writing down a loaded scenario: TOML (or a run's own scenario.json) with
`--set` overrides applied to the raw document (contracts.overrides) before the contract
(contracts.scenario) validates it; the fully-defaulted document a run records, its digest, and a
standalone one (paths made absolute) for a campaign's worst runs."""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from usvcosim.contracts.overrides import ScenarioError, apply_override, problem
from usvcosim.contracts.plant import builtin_fmu
from usvcosim.contracts.scenario import Scenario


def validate_scenario(doc: dict[str, Any], source: str = "<scenario>", source_dir: str = ".") -> Scenario:
    try:
        return Scenario.model_validate({**doc, "source_dir": source_dir})
    except ValidationError as exc:
        raise ScenarioError(source, [problem(e["loc"], e["msg"]) for e in exc.errors()]) from None


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Read, override and validate a scenario file: TOML, or JSON for a `.json` file (a run's own
    `scenario.json`, the fully-defaulted scenario it ran: rerun or join it as it was). ScenarioError
    names every problem."""
    path = Path(path)
    if not path.exists():
        raise ScenarioError(str(path), ["file not found"])
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:  # a folder, no permission, not text
        raise ScenarioError(str(path), [f"cannot read it: {exc}"]) from None
    if path.suffix == ".json":
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ScenarioError(str(path), [f"not valid JSON: {exc}"]) from None
        if not isinstance(doc, dict):
            raise ScenarioError(str(path), ["not a scenario: the JSON is not an object"])
    else:
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(str(path), [f"not valid TOML: {exc}"]) from None
    if "source_dir" in doc:
        raise ScenarioError(str(path), ["source_dir: Extra inputs are not permitted"])
    if overrides:
        before = json.loads(json.dumps(doc))
        for item in overrides:
            apply_override(doc, item)
        fmu_relative_to(before, doc, Path.cwd())  # typed on the command line: relative to where it was typed
    return validate_scenario(doc, str(path), str(path.resolve().parent))


def plant_tables(doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The tables of a scenario document that may name a plant file, by key path: `plant` and each
    `vessels[i].plant`."""
    tables = {"plant": doc.get("plant")}
    vessels = doc.get("vessels")
    if isinstance(vessels, list):
        tables |= {f"vessels[{i}].plant": v.get("plant") for i, v in enumerate(vessels) if isinstance(v, dict)}
    return {k: t for k, t in tables.items() if isinstance(t, dict)}


def fmu_relative_to(before: dict[str, Any], after: dict[str, Any], where: Path) -> None:
    """A relative plant file (`plant.fmu`, `vessels[i].plant.fmu`) that overrides gave (`before` -> `after`)
    is relative to where they were given, `where`: the working folder for `--set` on the command line, the
    campaign file's folder for a campaign's settings. One the scenario file itself has stays relative to that
    file (`source_dir`)."""
    earlier = {k: t.get("fmu") for k, t in plant_tables(before).items()}
    for key, table in plant_tables(after).items():
        given = table.get("fmu")
        if (isinstance(given, str) and not builtin_fmu(given) and given != earlier.get(key)
                and not Path(given).expanduser().is_absolute()):
            table["fmu"] = str((where / given).resolve())


def scenario_document(scenario: Scenario) -> dict[str, Any]:
    """The fully-defaulted scenario as a plain dict (recorded in summary.json and MCAP metadata)."""
    return scenario.model_dump(mode="json")


def scenario_digest(scenario: Scenario) -> str:
    """What every participant of a distributed run must agree on (the runner refuses a service started with
    another scenario, services.runtime.supervisor): the fully-defaulted scenario, but for where its plant
    FMU lies on each host (a built-in name in the file, the built file's path in the runner's scenario.json,
    /opt/usvcosim/... in a container)."""
    doc = scenario_document(scenario)
    for table in plant_tables(doc).values():
        table.pop("fmu", None)
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def _without_none(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _without_none(v) for k, v in x.items() if v is not None}
    if isinstance(x, list):
        return [_without_none(v) for v in x]
    return x


def standalone_document(scenario: Scenario) -> dict[str, Any]:
    """The fully-defaulted scenario as a document that loads the same from any folder: a plant FMU given
    by a relative path is made absolute; no None (TOML has none; every such key defaults to None)."""
    doc = _without_none(scenario_document(scenario))
    for table in plant_tables(doc).values():
        fmu = table.get("fmu")
        if isinstance(fmu, str) and not builtin_fmu(fmu) and not Path(fmu).is_absolute():
            table["fmu"] = str((Path(scenario.source_dir) / fmu).resolve())
    return doc


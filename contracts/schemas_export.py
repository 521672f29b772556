"""Export the JSON Schema of every bus message, the scenario file, summary.json and the plant interface into
contracts/schemas/, so non-Python clients (a C++ HIL rig, a Rust tool) can rely on them.

    usvcosim export-schemas          write them
    usvcosim export-schemas --check  exit 1 if the checked-in files are out of date
"""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

from usvcosim.contracts.campaign import Campaign
from usvcosim.contracts.messages import CONTRACT_MESSAGES, SCHEMA_VERSION, PingAnswer
from usvcosim.contracts.plant import interface_as_json
from usvcosim.contracts.scenario import Scenario
from usvcosim.contracts.summary import RunSummary

SCHEMA_DIR = Path(str(files("usvcosim.contracts").joinpath("schemas")))  # package data: a folder on disk


def _dump(doc: dict) -> str:
    return json.dumps(doc, indent=2, sort_keys=True) + "\n"


def schema_documents() -> dict[str, str]:
    """File name -> content for every exported schema."""
    docs: dict[str, str] = {}
    for topic, cls in sorted((m.topic, m) for m in CONTRACT_MESSAGES):
        schema = cls.model_json_schema()
        schema["$id"] = f"usvcosim/messages/v{SCHEMA_VERSION}/{cls.__name__}"
        schema["x-usvcosim-topic"] = topic
        docs[f"{cls.__name__}.json"] = _dump(schema)
    scenario = Scenario.model_json_schema()
    scenario["properties"].pop("source_dir", None)
    docs["Scenario.json"] = _dump(scenario)
    summary = RunSummary.model_json_schema()
    summary["$id"] = f"usvcosim/summary/v{SCHEMA_VERSION}/RunSummary"
    docs["RunSummary.json"] = _dump(summary)
    docs["Campaign.json"] = _dump(Campaign.model_json_schema())
    ping = PingAnswer.model_json_schema()
    ping["$id"] = f"usvcosim/ping/v{SCHEMA_VERSION}/PingAnswer"
    docs["PingAnswer.json"] = _dump(ping)
    docs["plant_interface.json"] = _dump(interface_as_json())
    return docs


def export_schemas(directory: Path = SCHEMA_DIR) -> list[Path]:
    """Write every schema; a schema file of a contract that no longer exists is removed."""
    directory.mkdir(parents=True, exist_ok=True)
    docs = schema_documents()
    for old in directory.glob("*.json"):
        if old.name not in docs:
            old.unlink()
    written = []
    for name, text in docs.items():
        path = directory / name
        path.write_text(text)
        written.append(path)
    return written


def check_schemas(directory: Path = SCHEMA_DIR) -> list[str]:
    """Names of schema files that are missing, differ from the models, or belong to no contract."""
    docs = schema_documents()
    stale = [name for name, text in docs.items()
             if not (directory / name).exists() or (directory / name).read_text() != text]
    return stale + sorted(p.name for p in directory.glob("*.json") if p.name not in docs)

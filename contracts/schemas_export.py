"""Export the JSON Schema of every bus message, the scenario file and the plant interface into
contracts/schemas/, so non-Python clients (a C++ HIL rig, a Rust tool) can rely on them.

    usvcosim export-schemas          write them
    usvcosim export-schemas --check  exit 1 if the checked-in files are out of date
"""

from __future__ import annotations

import json
from pathlib import Path

from contracts.messages import MESSAGE_TYPES, SCHEMA_VERSION
from contracts.plant import interface_as_json
from contracts.scenario import Scenario

SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"


def _dump(doc: dict) -> str:
    return json.dumps(doc, indent=2, sort_keys=True) + "\n"


def schema_documents() -> dict[str, str]:
    """File name -> content for every exported schema."""
    docs: dict[str, str] = {}
    for topic, cls in sorted(MESSAGE_TYPES.items()):
        schema = cls.model_json_schema()
        schema["$id"] = f"usvcosim/messages/v{SCHEMA_VERSION}/{cls.__name__}"
        schema["x-usvcosim-topic"] = topic
        docs[f"{cls.__name__}.json"] = _dump(schema)
    scenario = Scenario.model_json_schema()
    scenario["properties"].pop("source_dir", None)
    docs["Scenario.json"] = _dump(scenario)
    docs["plant_interface.json"] = _dump(interface_as_json())
    return docs


def export_schemas(directory: Path = SCHEMA_DIR) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in schema_documents().items():
        path = directory / name
        path.write_text(text)
        written.append(path)
    return written


def check_schemas(directory: Path = SCHEMA_DIR) -> list[str]:
    """Names of schema files that are missing or differ from the models."""
    stale = []
    for name, text in schema_documents().items():
        path = directory / name
        if not path.exists() or path.read_text() != text:
            stale.append(name)
    return stale

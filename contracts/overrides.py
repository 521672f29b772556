"""Key paths as users write them (`vessels[0].plan[1].at_s`): pydantic error locations turned into
one, and `--set key.path=value` overrides applied to a raw TOML document before it is validated
(scenarios and campaigns). A path or an assignment that cannot be is a `ScenarioError`."""

from __future__ import annotations

import re
import tomllib
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from usvcosim.contracts.errors import UserError

M = TypeVar("M", bound=BaseModel)


class ScenarioError(UserError, ValueError):
    """The scenario is invalid; `problems` holds one 'key.path: reason' line per problem."""

    def __init__(self, source: str, problems: list[str]):
        self.source = source
        self.problems = problems
        super().__init__(f"invalid scenario {source}:\n  " + "\n  ".join(problems))

    def of(self, source: str) -> ScenarioError:
        """The same problems, said of `source` (a file): a check that runs on a loaded scenario (a kind's
        `prepare`) does not know which file it came from."""
        return self if self.source == source else ScenarioError(source, self.problems)


def key_path(loc: tuple[Any, ...]) -> str:
    """A pydantic error location as the key path users write: `vessels[0].plan[1].at_s`."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "<root>"


def problem(loc: tuple[Any, ...], msg: str) -> str:
    """`key.path: reason`. A check across sections (a whole model's validator) names its key itself:
    `vessels[1]: ...` rather than `<root>: Value error, vessels[1]: ...`."""
    if not loc and msg.startswith("Value error, "):
        msg = msg.removeprefix("Value error, ")
        if re.match(r"[A-Za-z_][\w.\[\]]*: ", msg):
            return msg
    return f"{key_path(loc)}: {msg}"


def validate_table(model: type[M], table: Any, where: str, source: str = "scenario") -> M:
    """A table of the scenario that a plug-in (a service kind, a COLAV method) validates with its own
    pydantic model: its problems named by their key paths under `where` (`kinds.sonar.range_m`), a
    ScenarioError as for the scenario's own sections."""
    try:
        return model.model_validate(table if table is not None else {})
    except ValidationError as exc:
        raise ScenarioError(source, [f"{where}.{problem(e['loc'], e['msg'])}" if e["loc"]
                                     else f"{where}: {e['msg'].removeprefix('Value error, ')}"
                                     for e in exc.errors()]) from None


_PATH_CHUNK = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def _parse_path(path: str) -> list[str | int]:
    """`vessels[0].plan[1].at_s` -> ["vessels", 0, "plan", 1, "at_s"]; ScenarioError for anything else."""
    parts: list[str | int] = []
    for chunk in path.split("."):
        m = _PATH_CHUNK.match(chunk)
        if m is None:
            raise ScenarioError("--set", [f"{path or '<empty>'}: not a key path (write it as "
                                          "section.key or list[index].key, e.g. vessels[0].east_m)"])
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\d+", m.group(2)))
    return parts


def apply_override(doc: dict[str, Any], assignment: str) -> None:
    """Apply one `key.path[i].name=value` override in place; the value is parsed as TOML."""
    if "=" not in assignment:
        raise ScenarioError("--set", [f"{assignment!r}: expected key=value"])
    path, raw = assignment.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    set_key(doc, path.strip(), value)


def set_key(doc: dict[str, Any], path: str, value: Any) -> None:
    """Set `key.path[i].name` to value in place (tables on the way are made); ScenarioError if a list
    index or a key in the way does not exist."""
    parts = _parse_path(path)
    node: Any = doc
    for i, part in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        try:
            if isinstance(part, int):
                node = node[part]
            else:
                node = node.setdefault(part, [] if isinstance(nxt, int) else {})
        except (IndexError, KeyError, TypeError, AttributeError):
            raise ScenarioError("--set", [f"{path}: no such key path in the scenario"]) from None
    last = parts[-1]
    try:
        node[last] = value
    except (IndexError, TypeError):
        raise ScenarioError("--set", [f"{path}: no such key path in the scenario"]) from None

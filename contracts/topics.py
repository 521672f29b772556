"""The key-expression scheme; the only place key strings are built or parsed.

    usvcosim/<run>/<service>/<vessel>/<topic>

`<service>` is the service kind (plant, controller, colav, traffic, recorder, clock, runner, or a
plug-in kind's name), `<vessel>` a vessel name or `_` where the message is not per vessel, `<topic>`
the message's topic (its type's `topic`: services.kinds.message_types). Liveliness tokens live at
usvcosim/<run>/<instance>/_/alive, where the instance name replaces '@' by '.' (`controller@odin` ->
`controller.odin`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from usvcosim.contracts.errors import InputError

PREFIX = "usvcosim"
NONE = "_"
_SEGMENT = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_\-]*$")


def check_segment(value: str, what: str) -> str:
    """A name usable as one key segment (no '/', '*', '$', '@', '.', spaces), as a file name and as a
    command-line word: letters, digits, '_' and '-', starting with a letter or digit ('_' alone is the
    segment for "no vessel")."""
    if not _SEGMENT.match(value):
        raise InputError(f"{what} {value!r}: use letters, digits, '_' and '-', starting with a letter or digit")
    return value


_RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_\-]{0,63}$")


def check_run_id(value: str) -> str:
    """A run id: one key segment that also works as a command-line word and a file name (it starts
    with a letter or digit, at most 64 characters)."""
    if not _RUN_ID.match(value):
        raise InputError(f"run id {value!r}: use 1-64 letters, digits, '_' and '-', starting with a letter or digit")
    return value


def safe_name(name: str, limit: int = 40) -> str:
    """A free-text name (a scenario's) as a file-name and key-segment part: every other character
    becomes '-', leading dots and dashes go (so it can never be a path or an option)."""
    safe = "".join(c if (c.isascii() and c.isalnum()) or c in "-_" else "-" for c in name)[:limit].lstrip("-.")
    return safe or "run"


@dataclass(frozen=True)
class Key:
    run: str
    service: str
    vessel: str
    topic: str

    def __str__(self) -> str:
        return f"{PREFIX}/{self.run}/{self.service}/{self.vessel}/{self.topic}"


def key(run: str, service: str, topic: str, vessel: str | None = None) -> str:
    return str(Key(run, service, vessel or NONE, topic))


def parse(key_expr: str) -> Key:
    parts = str(key_expr).split("/")
    if len(parts) != 5 or parts[0] != PREFIX:
        raise ValueError(f"not a usvcosim key: {key_expr!r}")
    return Key(*parts[1:])


def topic_of(key_expr: str) -> str:
    """The topic segment of a usvcosim key, "" for any other key (which then decodes as malformed)."""
    try:
        return parse(key_expr).topic
    except ValueError:
        return ""


def state(run: str, vessel: str) -> str:
    return key(run, "plant", "state", vessel)


def command(run: str, vessel: str) -> str:
    return key(run, "controller", "command", vessel)


def reference(run: str, vessel: str) -> str:
    """The references a vessel whose plant brings its own low-level control takes (plant.interface = reference)."""
    return key(run, "controller", "reference", vessel)


def formation(run: str, vessel: str | None = None) -> str:
    """FormationStatus of controller@vessel, or of the central controller (vessel None)."""
    return key(run, "controller", "formation", vessel)


def tracks(run: str, ground_truth: bool = False, source: str = "traffic") -> str:
    """The obstacle tracks the sensors see (traffic's, or another kind's: `colav.tracks_from`), or traffic's
    ground truth."""
    return key(run, source, "tracks", "truth" if ground_truth else NONE)


def colav(run: str, vessel: str | None = None) -> str:
    return key(run, "colav", "colav", vessel)


def tick(run: str) -> str:
    return key(run, "clock", "tick")


def done(run: str, instance: str) -> str:
    return key(run, instance_segment(instance), "done")


def status(run: str, instance: str) -> str:
    return key(run, instance_segment(instance), "status")


def control(run: str) -> str:
    return key(run, "runner", "control")


def telemetry(run: str, instance: str) -> str:
    """A service's step timing and link deliveries (contracts.messages.Telemetry)."""
    return key(run, instance_segment(instance), "telemetry")


def clock_offset(run: str) -> str:
    return key(run, "runner", "clock_offset")


def deadline_miss(run: str) -> str:
    return key(run, "clock", "deadline_miss")


def instance_segment(instance: str) -> str:
    return instance.replace("@", ".")


def instance_from_segment(segment: str) -> str:
    return segment.replace(".", "@", 1)


def ping(run: str, instance: str) -> str:
    """A service's queryable that answers while its process runs (the supervisor's "are you there")."""
    return key(run, instance_segment(instance), "ping")


def alive(run: str, instance: str) -> str:
    return key(run, instance_segment(instance), "alive")


def alive_pattern(run: str) -> str:
    return f"{PREFIX}/{run}/*/{NONE}/alive"


def all_pattern(run: str) -> str:
    """Every message of a run (the recorder's subscription)."""
    return f"{PREFIX}/{run}/**"


def done_pattern(run: str) -> str:
    return f"{PREFIX}/{run}/*/{NONE}/done"


def status_pattern(run: str) -> str:
    return f"{PREFIX}/{run}/*/{NONE}/status"


def matches(pattern: str, key_expr: str) -> bool:
    """Whether a key matches a key expression with `*` (one chunk) and `**` (any chunks)."""
    return _match(pattern.split("/"), str(key_expr).split("/"))


def _match(pat: list[str], parts: list[str]) -> bool:
    if not pat:
        return not parts
    if pat[0] == "**":
        return any(_match(pat[1:], parts[i:]) for i in range(len(parts) + 1))
    if not parts:
        return False
    return (pat[0] == "*" or pat[0] == parts[0]) and _match(pat[1:], parts[1:])

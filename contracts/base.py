"""Building blocks shared by every contract: strict models, finite floats, the COLREGs vocabulary."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

Finite = Annotated[float, Field(allow_inf_nan=False)]

#: COLREGs roles of the own formation towards an obstacle (thesis 5.17-5.25), and the turn taken.
ColregsRole = Literal["head-on", "give-way", "stand-on", "overtaking", "overtaken", "static"]
Turn = Literal["starboard", "port", "none"]
#: What the formation's path is made of (6.51-6.60): straight lines and the arcs of inscribed circles.
SegmentKind = Literal["line", "arc"]


class Strict(BaseModel):
    """A contract model: unknown fields are refused, floats must be finite."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=False, allow_inf_nan=False)


class Section(BaseModel):
    """A section of a scenario or campaign file: unknown keys are refused, floats must be finite, defaults are
    validated too."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)

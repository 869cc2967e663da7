"""A pseudonymous study subject: no names, only what the analysis may need."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

SUBJECT_ID_PATTERN = r"^[A-Za-z0-9]+$"  # BIDS label: alphanumeric only


class Subject(BaseModel):
    model_config = ConfigDict(extra="forbid")

    schema_version: int = 1
    id: str = Field(pattern=SUBJECT_ID_PATTERN, max_length=32)
    age: int | None = Field(default=None, ge=0, le=130)
    sex: Literal["M", "F", "O", "n/a"] | None = None
    handedness: Literal["R", "L", "A", "n/a"] | None = None
    notes: str = ""

    @property
    def folder_name(self) -> str:
        return f"sub-{self.id}"

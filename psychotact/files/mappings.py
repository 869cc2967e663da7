"""Mapping files: TOML, human-editable, versioned, saved atomically with a backup."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from psychotact.errors import InputError
from psychotact.files.tomlfile import read_toml, save_toml, validate_as
from psychotact.model.forearm import Forearm, Role
from psychotact.model.mapping import Mapping

SCHEMA_VERSION = 1

HEADER = """psychotact sensor-to-pad mapping.
[sensors]: sensor id (1-64) = the pad(s) it drives (1-64). Leave a sensor out to unmap it.
Sensors: thumb 1-14, index 15-22, middle 23-30, ring 31-38, little 39-46, palm 47-64.
Pads: V1 1-16, V2 17-32 (volar), D1 33-48, D2 49-64 (dorsal), row-major, row 0 on top.
[forearm]: pads wired as anodes or not used; [forearm.channels]: pad = channel where
a pad is not wired to the channel of its own number."""


class _ForearmFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    anodes: list[int] = []
    unused: list[int] = []
    channels: dict[int, int] = {}

    @field_validator("anodes", "unused")
    @classmethod
    def _pads_in_range(cls, v: list[int]) -> list[int]:
        bad = [p for p in v if not 1 <= p <= 64]
        if bad:
            raise ValueError(f"unknown pad(s) {bad} (pads are 1-64)")
        if len(set(v)) != len(v):
            raise ValueError("a pad is listed twice")
        return v

    @field_validator("channels")
    @classmethod
    def _channel_keys(cls, v: dict[int, int]) -> dict[int, int]:
        bad = [p for p in v if not 1 <= p <= 64]
        if bad:
            raise ValueError(f"unknown pad(s) {bad} (pads are 1-64)")
        return v


class _MappingFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    schema_version: int
    name: str = "mapping"
    description: str = ""
    forearm: _ForearmFile = _ForearmFile()
    sensors: dict[int, list[int] | int] = Field(default_factory=dict)

    @field_validator("schema_version")
    @classmethod
    def _version(cls, v: int) -> int:
        if v != SCHEMA_VERSION:
            raise ValueError(
                f"schema_version {v} is not supported (this version reads {SCHEMA_VERSION})"
            )
        return v


def mapping_from_data(data: dict[str, Any], where: str, *, strict: bool = True) -> Mapping:
    parsed = validate_as(_MappingFile, data, where)
    both = set(parsed.forearm.anodes) & set(parsed.forearm.unused)
    if both:
        raise InputError(f"forearm: pad(s) {sorted(both)} are both anode and unused", where=where)
    sensors = {
        sid: tuple([pads] if isinstance(pads, int) else pads)
        for sid, pads in sorted(parsed.sensors.items())
    }
    mapping = Mapping(
        name=parsed.name,
        description=parsed.description,
        forearm=Forearm.build(
            anodes=parsed.forearm.anodes,
            unused=parsed.forearm.unused,
            channels=parsed.forearm.channels,
        ),
        sensors={s: p for s, p in sensors.items() if p},
    )
    if strict:
        errors = mapping.errors()
        if errors:
            first = errors[0]
            more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
            raise InputError(f"{first.field}: {first.message}{more}", where=where)
    return mapping


def load_mapping(path: Path, *, strict: bool = True) -> Mapping:
    """Read a mapping file; with ``strict``, a mapping with errors is refused."""
    return mapping_from_data(read_toml(path), str(path), strict=strict)


def mapping_to_data(mapping: Mapping) -> dict[str, Any]:
    fa = mapping.forearm
    channels = {str(p.id): p.channel for p in fa.pads if p.channel != p.id}
    forearm: dict[str, Any] = {
        "anodes": list(fa.anodes),
        "unused": list(fa.ids_with_role(Role.UNUSED)),
    }
    if channels:
        forearm["channels"] = channels
    return {
        "schema_version": SCHEMA_VERSION,
        "name": mapping.name,
        "description": mapping.description,
        "forearm": forearm,
        "sensors": {str(s): list(p) for s, p in sorted(mapping.sensors.items())},
    }


def save_mapping(path: Path, mapping: Mapping) -> None:
    """Write atomically; the file it replaces is kept as ``<name>.bak``."""
    save_toml(Path(path), mapping_to_data(mapping), header=HEADER, backup=True)

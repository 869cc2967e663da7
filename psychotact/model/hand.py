"""The sensorized prosthetic hand: 64 piezoelectric sensors in six regions.

Numbering (1-64) runs region by region, thumb first, and row-major inside each
region's array. Row 0 is the most distal row (fingertip, or the palm row next
to the fingers); columns run radial to ulnar (thumb side first), as seen on the
volar side.

| region | sensors | array |
|---|---|---|
| thumb  | 1-14  | rows of 4, 4, 4 and 2 (the proximal row is narrower) |
| index  | 15-22 | 4 rows x 2 columns (identical fingertip arrays) |
| middle | 23-30 | 4 x 2 |
| ring   | 31-38 | 4 x 2 |
| little | 39-46 | 4 x 2 |
| palm   | 47-64 | 4 rows x 4 columns, then 2 sensors at the heel (row 4, columns 1-2) |
"""

from __future__ import annotations

from enum import StrEnum
from functools import cache

from pydantic import BaseModel, ConfigDict

N_SENSORS = 64


class Region(StrEnum):
    THUMB = "thumb"
    INDEX = "index"
    MIDDLE = "middle"
    RING = "ring"
    LITTLE = "little"
    PALM = "palm"


DIGITS: tuple[Region, ...] = (
    Region.THUMB,
    Region.INDEX,
    Region.MIDDLE,
    Region.RING,
    Region.LITTLE,
)

# (row, column) of every sensor inside its region's array, in numbering order.
_FINGERTIP = tuple((r, c) for r in range(4) for c in range(2))
REGION_LAYOUT: dict[Region, tuple[tuple[int, int], ...]] = {
    Region.THUMB: (*tuple((r, c) for r in range(3) for c in range(4)), (3, 0), (3, 1)),
    Region.INDEX: _FINGERTIP,
    Region.MIDDLE: _FINGERTIP,
    Region.RING: _FINGERTIP,
    Region.LITTLE: _FINGERTIP,
    Region.PALM: (*tuple((r, c) for r in range(4) for c in range(4)), (4, 1), (4, 2)),
}


class Sensor(BaseModel):
    model_config = ConfigDict(frozen=True)

    id: int
    region: Region
    row: int
    col: int
    index_in_region: int


@cache
def sensors() -> tuple[Sensor, ...]:
    """All 64 sensors in numbering order."""
    out: list[Sensor] = []
    for region in Region:
        for k, (row, col) in enumerate(REGION_LAYOUT[region]):
            out.append(Sensor(id=len(out) + 1, region=region, row=row, col=col, index_in_region=k))
    assert len(out) == N_SENSORS
    return tuple(out)


def sensor(sensor_id: int) -> Sensor:
    if not 1 <= sensor_id <= N_SENSORS:
        raise KeyError(f"no sensor {sensor_id} (sensors are 1-{N_SENSORS})")
    return sensors()[sensor_id - 1]


@cache
def region_sensors(region: Region | str) -> tuple[int, ...]:
    """Sensor ids of one region, distal first."""
    region = Region(region)
    return tuple(s.id for s in sensors() if s.region == region)


@cache
def adjacent_sensors() -> tuple[tuple[int, ...], ...]:
    """Per sensor (in numbering order), the ids of its direct neighbours in the same array
    (one row or one column away): where crosstalk between sensors comes from."""
    cells = {(s.region, s.row, s.col): s.id for s in sensors()}
    return tuple(
        tuple(
            other
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if (other := cells.get((s.region, s.row + dr, s.col + dc))) is not None
        )
        for s in sensors()
    )


# Anatomical neighbours, used to tell a near-miss from a far error in FD.
# Adjacent digits neighbour each other; the palm touches every digit's base,
# but in the study the palm was confused only with the thumb, which sits on
# the same (dorsal) forearm side. We call the palm a neighbour of every digit:
# every digit joins the palm, so a palm error is never a long-range error.
REGION_NEIGHBOURS: dict[Region, frozenset[Region]] = {
    Region.THUMB: frozenset({Region.INDEX, Region.PALM}),
    Region.INDEX: frozenset({Region.THUMB, Region.MIDDLE, Region.PALM}),
    Region.MIDDLE: frozenset({Region.INDEX, Region.RING, Region.PALM}),
    Region.RING: frozenset({Region.MIDDLE, Region.LITTLE, Region.PALM}),
    Region.LITTLE: frozenset({Region.RING, Region.PALM}),
    Region.PALM: frozenset(DIGITS),
}


def region_shape(region: Region | str) -> tuple[int, int]:
    """(rows, columns) of the bounding box of a region's array."""
    layout = REGION_LAYOUT[Region(region)]
    return max(r for r, _ in layout) + 1, max(c for _, c in layout) + 1

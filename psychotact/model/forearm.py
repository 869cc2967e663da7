"""The forearm: four 4x4 matrix electrodes, 64 pads, each wired to one channel.

Pads are numbered 1-64 electrode by electrode (V1, V2, D1, D2), row-major;
row 0 is the top row as drawn, the end of the matrix towards the hand.
By default pad n is wired to stimulator channel n.
"""

from __future__ import annotations

from enum import StrEnum

from pydantic import BaseModel, ConfigDict, Field

N_CHANNELS = 64
ROWS = COLS = 4
PADS_PER_ELECTRODE = ROWS * COLS


class Side(StrEnum):
    VOLAR = "volar"
    DORSAL = "dorsal"


class Role(StrEnum):
    CATHODE = "cathode"
    ANODE = "anode"
    UNUSED = "unused"


class Electrode(BaseModel):
    model_config = ConfigDict(frozen=True)

    name: str
    side: Side
    first_pad: int


ELECTRODES: tuple[Electrode, ...] = (
    Electrode(name="V1", side=Side.VOLAR, first_pad=1),
    Electrode(name="V2", side=Side.VOLAR, first_pad=17),
    Electrode(name="D1", side=Side.DORSAL, first_pad=33),
    Electrode(name="D2", side=Side.DORSAL, first_pad=49),
)
ELECTRODE_NAMES = tuple(e.name for e in ELECTRODES)
N_PADS = len(ELECTRODES) * PADS_PER_ELECTRODE


class Pad(BaseModel):
    model_config = ConfigDict(frozen=True)

    id: int
    electrode: str
    row: int
    col: int
    channel: int
    role: Role = Role.CATHODE


def electrode(name: str) -> Electrode:
    for e in ELECTRODES:
        if e.name == name:
            return e
    raise KeyError(f"no electrode {name!r} (electrodes are {', '.join(ELECTRODE_NAMES)})")


def pad_position(pad_id: int) -> tuple[str, int, int]:
    """(electrode name, row, column) of a pad id."""
    if not 1 <= pad_id <= N_PADS:
        raise KeyError(f"no pad {pad_id} (pads are 1-{N_PADS})")
    k = pad_id - 1
    e = ELECTRODES[k // PADS_PER_ELECTRODE]
    within = k % PADS_PER_ELECTRODE
    return e.name, within // COLS, within % COLS


def pad_id_at(electrode_name: str, row: int, col: int) -> int:
    if not (0 <= row < ROWS and 0 <= col < COLS):
        raise KeyError(f"no pad at row {row}, column {col} (rows and columns are 0-3)")
    return electrode(electrode_name).first_pad + row * COLS + col


class Forearm(BaseModel):
    """The wiring of one subject's set-up: every pad's role and channel."""

    model_config = ConfigDict(frozen=True)

    pads: tuple[Pad, ...] = Field(min_length=N_PADS, max_length=N_PADS)

    @classmethod
    def build(
        cls,
        anodes: tuple[int, ...] | list[int] = (),
        unused: tuple[int, ...] | list[int] = (),
        channels: dict[int, int] | None = None,
    ) -> Forearm:
        channels = channels or {}
        pads = []
        for pad_id in range(1, N_PADS + 1):
            name, row, col = pad_position(pad_id)
            role = (
                Role.ANODE
                if pad_id in anodes
                else Role.UNUSED
                if pad_id in unused
                else Role.CATHODE
            )
            pads.append(
                Pad(
                    id=pad_id,
                    electrode=name,
                    row=row,
                    col=col,
                    channel=channels.get(pad_id, pad_id),
                    role=role,
                )
            )
        return cls(pads=tuple(pads))

    def pad(self, pad_id: int) -> Pad:
        pad_position(pad_id)  # range check with a clear message
        return self.pads[pad_id - 1]

    def with_role(self, pad_id: int, role: Role) -> Forearm:
        pads = list(self.pads)
        pads[pad_id - 1] = self.pad(pad_id).model_copy(update={"role": role})
        return Forearm(pads=tuple(pads))

    def ids_with_role(self, role: Role) -> tuple[int, ...]:
        return tuple(p.id for p in self.pads if p.role == role)

    @property
    def cathodes(self) -> tuple[int, ...]:
        return self.ids_with_role(Role.CATHODE)

    @property
    def anodes(self) -> tuple[int, ...]:
        return self.ids_with_role(Role.ANODE)

    def channel_of(self, pad_id: int) -> int:
        return self.pad(pad_id).channel

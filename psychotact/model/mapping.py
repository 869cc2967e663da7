"""Which pad(s) each sensor drives, and what is wrong or unusual about it.

A mapping is a forearm wiring (matrix positions and anode electrodes) plus, for every
sensor, a tuple of pads (usually one; none for an unmapped sensor; several
for hybrid or scanning codes). Several sensors may drive one pad (regional
grouping). Validation never raises: it returns issues, errors and warnings,
so an editor can show them live.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from enum import StrEnum

from pydantic import BaseModel, ConfigDict

from psychotact.model.forearm import N_CHANNELS, N_PADS, Forearm, Role
from psychotact.model.hand import N_SENSORS, sensor


class Level(StrEnum):
    ERROR = "error"
    WARNING = "warning"


class Issue(BaseModel):
    model_config = ConfigDict(frozen=True)

    level: Level
    field: str
    message: str

    def __str__(self) -> str:
        return f"{self.level}: {self.field}: {self.message}"


class Mapping(BaseModel):
    model_config = ConfigDict(frozen=True)

    name: str = "mapping"
    description: str = ""
    forearm: Forearm
    # sensor id -> pads it drives; a sensor missing here is unmapped.
    sensors: dict[int, tuple[int, ...]]

    def pads_of(self, sensor_id: int) -> tuple[int, ...]:
        return self.sensors.get(sensor_id, ())

    def sensors_of(self, pad_id: int) -> tuple[int, ...]:
        return tuple(s for s, pads in sorted(self.sensors.items()) if pad_id in pads)

    def pads_for(self, sensor_ids: Iterable[int]) -> frozenset[int]:
        """The pads driven by a set of sensors in contact."""
        out: set[int] = set()
        for s in sensor_ids:
            out.update(self.sensors.get(s, ()))
        return frozenset(out)

    @property
    def unmapped(self) -> tuple[int, ...]:
        return tuple(s for s in range(1, N_SENSORS + 1) if not self.sensors.get(s))

    @property
    def shared_pads(self) -> dict[int, tuple[int, ...]]:
        """Pads driven by more than one sensor -> those sensors."""
        counts = Counter(p for pads in self.sensors.values() for p in set(pads))
        return {p: self.sensors_of(p) for p in sorted(counts) if counts[p] > 1}

    @property
    def driven_pads(self) -> tuple[int, ...]:
        return tuple(sorted({p for pads in self.sensors.values() for p in pads}))

    # --- edits (each returns a new mapping) ---
    def assign(self, sensor_id: int, pad_id: int) -> Mapping:
        """Make the sensor drive exactly this pad."""
        return self._with_sensors({**self.sensors, sensor_id: (pad_id,)})

    def add_pad(self, sensor_id: int, pad_id: int) -> Mapping:
        pads = self.pads_of(sensor_id)
        if pad_id in pads:
            return self
        return self._with_sensors({**self.sensors, sensor_id: (*pads, pad_id)})

    def clear(self, sensor_id: int) -> Mapping:
        sensors = dict(self.sensors)
        sensors.pop(sensor_id, None)
        return self._with_sensors(sensors)

    def swap(self, sensor_a: int, sensor_b: int) -> Mapping:
        sensors = dict(self.sensors)
        a, b = self.pads_of(sensor_a), self.pads_of(sensor_b)
        for sid, pads in ((sensor_a, b), (sensor_b, a)):
            if pads:
                sensors[sid] = pads
            else:
                sensors.pop(sid, None)
        return self._with_sensors(sensors)

    def set_role(self, pad_id: int, role: Role) -> Mapping:
        """A matrix position's role; making it a cathode takes an anode off its channel."""
        fa = self.forearm.with_role(pad_id, role)
        if role == Role.CATHODE:
            fa = fa.without_anode(fa.channel_of(pad_id))
        return self.model_copy(update={"forearm": fa})

    def set_anode(self, pad_id: int) -> Mapping:
        """The channel of this position goes to an anode electrode; the position is unconnected."""
        return self.model_copy(
            update={"forearm": self.forearm.with_anode(self.forearm.channel_of(pad_id))}
        )

    def _with_sensors(self, sensors: dict[int, tuple[int, ...]]) -> Mapping:
        return self.model_copy(update={"sensors": dict(sorted(sensors.items()))})

    # --- validation ---
    def issues(self) -> list[Issue]:
        out: list[Issue] = []
        err = lambda f, m: out.append(Issue(level=Level.ERROR, field=f, message=m))  # noqa: E731
        warn = lambda f, m: out.append(Issue(level=Level.WARNING, field=f, message=m))  # noqa: E731

        for sid, pads in sorted(self.sensors.items()):
            field = f"sensors.{sid}"
            if not 1 <= sid <= N_SENSORS:
                err(field, f"unknown sensor {sid} (sensors are 1-{N_SENSORS})")
                continue
            if len(set(pads)) != len(pads):
                err(field, "the same pad is listed twice")
            for pad_id in pads:
                if not 1 <= pad_id <= N_PADS:
                    err(field, f"unknown pad {pad_id} (pads are 1-{N_PADS})")
                    continue
                pad = self.forearm.pad(pad_id)
                if pad.role != Role.CATHODE:
                    anode = self.forearm.anode_on(pad.channel)
                    why = f": channel {pad.channel} goes to anode {anode.name}" if anode else ""
                    err(field, f"sensor {sid} drives pad {pad_id}, which is unconnected{why}")

        by_channel: dict[int, list[str]] = {}
        for pad in self.forearm.pads:
            if not 1 <= pad.channel <= N_CHANNELS:
                err(
                    f"forearm.channels.{pad.id}",
                    f"pad {pad.id} is wired to channel {pad.channel} (channels are 1-{N_CHANNELS})",
                )
            elif pad.role == Role.CATHODE and pad.channel != pad.id:
                err(
                    f"forearm.channels.{pad.id}",
                    f"pad {pad.id} is wired to channel {pad.channel}: a pad must be on the "
                    "channel of its own number (the driver addresses channels by pad id)",
                )
            if pad.role == Role.CATHODE:
                by_channel.setdefault(pad.channel, []).append(f"pad {pad.id}")
        seen: set[str] = set()
        for anode in self.forearm.anode_electrodes:
            field = f"forearm.anodes.{anode.name}"
            if anode.name in seen:
                err(field, f"two anode electrodes are named {anode.name}")
            seen.add(anode.name)
            if not 1 <= anode.channel <= N_CHANNELS:
                err(
                    field,
                    f"anode {anode.name} is on channel {anode.channel} (channels are 1-{N_CHANNELS})",
                )
            by_channel.setdefault(anode.channel, []).append(f"anode {anode.name}")
        for channel, users in sorted(by_channel.items()):
            if len(users) > 1:
                err(
                    f"forearm.channel.{channel}", f"channel {channel} goes to {' and '.join(users)}"
                )

        if not self.forearm.anodes:
            warn("forearm.anodes", "no anode electrode: the stimulation circuit needs a return")
        unmapped = self.unmapped
        if unmapped:
            names = ", ".join(f"{s} ({sensor(s).region.value})" for s in unmapped)
            warn("sensors", f"{len(unmapped)} sensor(s) drive no pad: {names}")
        for pad_id, shared_by in self.shared_pads.items():
            warn(
                f"pads.{pad_id}",
                f"pad {pad_id} is shared by sensors {', '.join(map(str, shared_by))}",
            )
        idle = [
            p.id for p in self.forearm.pads if p.role == Role.CATHODE and not self.sensors_of(p.id)
        ]
        if idle:
            warn(
                "forearm",
                f"cathode pad(s) {', '.join(map(str, idle))} have no sensor: calibrated, never "
                "driven (give them a sensor, or mark them unconnected with n)",
            )
        return out

    def errors(self) -> list[Issue]:
        return [i for i in self.issues() if i.level == Level.ERROR]

    def warnings(self) -> list[Issue]:
        return [i for i in self.issues() if i.level == Level.WARNING]

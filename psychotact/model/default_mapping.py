"""The default sensor-to-pad mapping: the thesis's topographic transposition.

The choices, and why (thesis section 5.2.3-5.2.4):

* **Volar side, V1 and V2 side by side.** V1 carries index (columns 0-1) and
  middle (columns 2-3): on the volar forearm the index sits left of the
  middle finger, keeping the fingers' lateral order. V2 carries ring
  (columns 0-1) and little (columns 2-3), so the middle (right of V1) lies
  next to the ring (left of V2): neighbouring fingers, neighbouring regions.
* **Within a finger, top to bottom = fingertip to proximal.** A fingertip
  array is 4 rows x 2 columns; its row r goes to matrix row r, its column c
  to the finger's column c. One sensor, one pad, one channel.
* **Thumb and palm on the dorsal side, each with its own matrix.** D1 holds
  the thumb's 14 sensors in their own array shape (rows of 4, 4, 4, 2).
* **The anodes are not matrix pads.** Two large self-adhesive electrodes, the
  common return on the dorsal side between the dorsal matrices, each on a
  stimulator channel of its own: 62 channels to matrix pads + 2 to the anode
  electrodes = 64 channels (thesis 5.2.1, 62 cathodes and 2 anodes; 5.2.2, two
  larger self-adhesive electrodes as common references). The anodes take
  channels 47 and 48, so D1's two free positions (row 3, columns 2-3: pads 47
  and 48, the corner next to the anodes) are **unconnected**. Which channels
  the anodes were on is not in the thesis: that choice is ours.
* **D2 holds the palm.** Its 4 x 4 rows take the palm's 4 x 4 block one to
  one. The palm's two heel sensors (63, 64: row 4, columns 1-2) have no pad
  left; rather than leave them silent they **share** the pads of the sensors
  just distal to them (sensors 60 and 61, D2 pads 62 and 63). An editor
  shows these two shared pads as warnings; clearing them makes the sensors
  unmapped instead.
"""

from __future__ import annotations

from psychotact.model.forearm import Forearm, pad_id_at
from psychotact.model.hand import Region, sensors
from psychotact.model.mapping import Mapping

# region -> (electrode, first column) for the regions placed one to one.
_PLACEMENT: dict[Region, tuple[str, int]] = {
    Region.INDEX: ("V1", 0),
    Region.MIDDLE: ("V1", 2),
    Region.RING: ("V2", 0),
    Region.LITTLE: ("V2", 2),
    Region.THUMB: ("D1", 0),
    Region.PALM: ("D2", 0),
}
UNCONNECTED_PADS: tuple[int, int] = (pad_id_at("D1", 3, 2), pad_id_at("D1", 3, 3))
ANODE_CHANNELS: tuple[int, int] = UNCONNECTED_PADS  # the channels of those numbers
_MATRIX_ROWS = 4


def default_mapping() -> Mapping:
    assignments: dict[int, tuple[int, ...]] = {}
    for s in sensors():
        electrode_name, first_col = _PLACEMENT[s.region]
        # Rows past the matrix (the palm's heel) share the pad just above.
        row = min(s.row, _MATRIX_ROWS - 1)
        assignments[s.id] = (pad_id_at(electrode_name, row, first_col + s.col),)
    return Mapping(
        name="default",
        # words only: counts of pads or anodes went stale with the first edit (the
        # drawing and the editor count them from the mapping itself)
        description="Topographic one-to-one mapping after the thesis, chapter 5.",
        forearm=Forearm.build(anodes=ANODE_CHANNELS),
        sensors=assignments,
    )

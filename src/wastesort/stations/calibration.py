"""What a real cell measures once when it is set up, taken here from the station's geometry."""

from __future__ import annotations

import numpy as np

from wastesort.sense.cloud import Plane, plane_from_points


def support_plane(st, station: str) -> Plane:
    """The station's calibrated support, fitted from four of its corner points as the conveyor
    paper calibrates its belt; a real cell would measure these points once."""
    if station == "pedestals":
        z = float(st.pedestal_tops_W[0, 2])
    elif station == "conveyor":
        z = float(st.belt.top_z)
    else:
        z = 0.0
    corners = np.array([[0, 0, z], [1, 0, z], [0, 1, z], [1, 1, z]], float)
    return plane_from_points(corners).facing(np.array([0.0, 0.0, z + 1.0]))

"""The input checks of a joint controller's ``reset`` (shared by Ladrc and Pid)."""

from __future__ import annotations

import math
from typing import Any


def reset_inputs(controller: Any, position_rad: Any, command_nm: Any) -> tuple[float, float] | None:
    """Validated ``(y, u0)`` for ``controller.reset``, u0 clipped to the controller's limit.

    A non-finite measurement leaves the controller uninitialised with ``fault`` set and returns
    None; a non-finite command is replaced by 0 with ``fault`` set. ``controller`` provides
    ``_limit``, ``_note_fault(why)``, ``fault`` and ``_initialised``.
    """
    try:
        y = float(position_rad)
        u0 = float(command_nm)
    except (TypeError, ValueError):
        y = u0 = math.nan
    if not math.isfinite(y):
        controller._initialised = False
        controller._note_fault('non-finite measurement at reset')
        return None
    if not math.isfinite(u0):
        controller._note_fault('non-finite command at reset')
        u0 = 0.0
    else:
        controller.fault = None
    return y, min(max(u0, -controller._limit), controller._limit)

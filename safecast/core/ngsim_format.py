"""The NGSIM raw trajectory format, shared by its reader (``safecast.data.ngsim``) and the
simulator's writer (``safecast.sim.ngsim_writer``): 18 space-separated columns per vehicle and
frame, feet and feet/s on disk, 10 Hz frames."""

from __future__ import annotations

from safecast.core.contract import AgentType

FEET = 0.3048
"""Metres per foot (NGSIM's length unit)."""
NGSIM_RATE_HZ = 10.0
RAW_COLUMNS = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y",
    "Global_X", "Global_Y", "v_Length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID",
    "Preceding", "Following", "Space_Headway", "Time_Headway",
)  # fmt: skip
"""The published column order of ``trajectories-*.txt``."""
CLASS_TO_TYPE = {1: AgentType.BICYCLE, 2: AgentType.SMALL_VEHICLE, 3: AgentType.BIG_VEHICLE}
"""``v_Class`` codes (1 motorcycle, 2 car, 3 truck) as agent types (also the CS-LSTM ``.mat``
layouts' class column)."""

"""The bulk materials of the rig: one name each, read by scenarios, measured data and campaigns."""

MATERIALS = ("pellet", "sinter", "mixture")

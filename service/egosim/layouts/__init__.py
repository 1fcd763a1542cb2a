"""Foxglove layouts shipped with egosim (`egosim.foxglove_layout`)."""

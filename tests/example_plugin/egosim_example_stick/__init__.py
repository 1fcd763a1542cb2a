"""Example third-party egosim embodiment: a stick figure (see README.md)."""

"""egosim package."""

"""Test kit for egosim and third-party plugin authors: `conformance` (a pytest plugin) and test motions."""

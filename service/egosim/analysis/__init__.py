"""Analyses across result folders (issue #13, CONTRACT §9). The cross-embodiment invariance analysis of the seed
paper (López et al., ICDL 2026, §4): `run_invariance(result_dirs, out_dir, options=…)` → ``analysis.json`` and
figures. Light at import: numpy and scipy load with the functions that need them (docs/analysis.md)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["InvarianceOptions", "run_invariance", "read_result"]

if TYPE_CHECKING:  # pragma: no cover
    from egosim.analysis.invariance import run_invariance
    from egosim.analysis.options import InvarianceOptions
    from egosim.analysis.reader import read_result


def __getattr__(name: str) -> Any:
    if name == "run_invariance":
        from egosim.analysis.invariance import run_invariance

        return run_invariance
    if name == "InvarianceOptions":
        from egosim.analysis.options import InvarianceOptions

        return InvarianceOptions
    if name == "read_result":
        from egosim.analysis.reader import read_result

        return read_result
    raise AttributeError(name)

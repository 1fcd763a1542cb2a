"""Small text-table helpers shared by the TRC, MOT/STO and CSV readers."""

from __future__ import annotations

import numpy as np

from egosim.errors import InputError
from egosim.io.common import check_frames


def sniff_delimiter(lines: list[str]) -> str | None:
    """Tab, comma or semicolon by which splits the header lines most consistently; None = whitespace."""
    sample = "\n".join(lines[:20])
    for delim in ("\t", ",", ";"):
        if sample.count(delim) >= max(1, len(lines[:20]) // 2):
            return delim
    return None


def split(line: str, delim: str | None) -> list[str]:
    return [f.strip() for f in (line.split(delim) if delim else line.split())]


def parse_rows(
    lines: list[str], delim: str | None, n_cols: int, what: str, usecols: list[int] | None = None
) -> np.ndarray:
    """Numeric rows -> (N, n_cols) float array; empty cells and short rows give NaN; blank rows are skipped.
    With `usecols`, only those columns are parsed (the others stay NaN)."""
    keep = range(n_cols) if usecols is None else sorted(set(usecols))
    # filled in place: 8 bytes a value (a list of Python float rows took 32, and then a copy; #19)
    out = np.full((len(lines), n_cols), np.nan)
    count = 0
    for number, line in enumerate(lines, start=1):
        fields = split(line, delim)
        if not any(fields):
            continue
        fields = (fields + [""] * n_cols)[:n_cols]
        row = out[count]
        try:
            for i in keep:
                if fields[i]:
                    row[i] = float(fields[i])
        except ValueError:
            bad = next(f for f in fields if f and not _is_float(f))
            raise InputError(
                f"{what}: data row {number} has a non-numeric value {bad[:30]!r}; fix or trim the file"
            ) from None
        count += 1
    check_frames(count, what)
    return out[:count] if count < len(lines) else out


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True

"""Runs ezc3d in a child process: `python -m egosim.io.c3d_child IN.c3d OUT.npz`.

ezc3d is C++ and can crash (segfault) or hang on damaged files; parsing in a child keeps a bad upload from
taking the service down and lets the parent report a clean InputError instead.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def _param(params: dict, group: str, name: str, default=None):
    try:
        return params[group][name]["value"]
    except (KeyError, TypeError):
        return default


def extract(src: str, dst: str) -> None:
    import ezc3d

    c3d = ezc3d.c3d(src)
    params = c3d["parameters"]
    points = np.asarray(c3d["data"]["points"], dtype=np.float64)
    labels = list(_param(params, "POINT", "LABELS", []) or [])
    for extra in ("LABELS2", "LABELS3", "LABELS4"):
        labels += list(_param(params, "POINT", extra, []) or [])
    residuals = c3d["data"].get("meta_points", {}).get("residuals")
    analogs = np.asarray(c3d["data"].get("analogs", np.zeros((1, 0, 0))))
    units = _param(params, "POINT", "UNITS", [])
    meta = {
        "labels": [str(lb).strip() for lb in labels],
        "rate": float(np.ravel(_param(params, "POINT", "RATE", [0.0]) or [0.0])[0]),
        "units": [str(u) for u in (units if isinstance(units, list | tuple) else [units])],
        "analogs": int(analogs.shape[1]) if analogs.ndim == 3 else 0,
    }
    np.savez(
        dst,
        points=points,
        residuals=np.asarray(residuals if residuals is not None else np.zeros((1, 0, 0))),
        meta=np.array(json.dumps(meta)),
    )


if __name__ == "__main__":
    extract(sys.argv[1], sys.argv[2])

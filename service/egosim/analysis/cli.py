"""`egosim compare RESULT_DIR RESULT_DIR [RESULT_DIR …] --out DIR` (CONTRACT §9): the invariance analysis on the
output folders of `egosim retarget`. Registered by `egosim.cli.build_parser` through `add_compare_command`."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def _options(args: argparse.Namespace) -> dict[str, Any]:
    from egosim.cli import parse_option_pairs

    options = parse_option_pairs(args.option)
    flags = {"k_max": args.k_max, "permutations": args.permutations, "seed": args.seed, "window_s": args.window_s,
             "overlap": args.overlap, "modalities": args.modalities, "neighbours": args.neighbours}  # fmt: skip
    options.update({k: v for k, v in flags.items() if v is not None})
    return options


def cmd_compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    from egosim.analysis.invariance import headline, run_invariance

    progress = None
    if not args.json and sys.stderr.isatty():
        from egosim.cli import progress_printer

        progress = progress_printer(True)
    out = Path(args.out)
    result = run_invariance([Path(d) for d in args.result_dirs], out, options=_options(args), progress=progress)
    for warning in result.get("warnings") or ():
        print(f"egosim: warning: {warning}", file=sys.stderr)
    line = headline(result)
    line["analysis"] = str(out / "analysis.json")
    print(json.dumps(line, separators=(", ", ": "), allow_nan=False))
    return 0


def add_compare_command(sub) -> argparse.ArgumentParser:
    """Add `compare` to the `egosim` subcommands (`sub` from `add_subparsers`)."""
    p = sub.add_parser("compare", help="cross-embodiment invariance analysis of retarget outputs (one session, "
                       "several embodiments); see docs/analysis.md")  # fmt: skip
    p.add_argument("result_dirs", nargs="+", metavar="RESULT_DIR", help="--out folders of `egosim retarget` (2 or more)")
    p.add_argument("--out", required=True, help="output folder: analysis.json and the figures")
    p.add_argument("--k-max", type=int, dest="k_max", help="latent dimensions of the index curve, 1…K (default 50)")
    p.add_argument("--permutations", type=int, help="shuffles of the permutation tests (default 1000)")
    p.add_argument("--seed", type=int, help="random seed of the shuffles (default 0)")
    p.add_argument("--window-s", type=float, dest="window_s", help="window length in seconds (default 1.0)")
    p.add_argument("--overlap", type=float, help="fraction of a window shared with the next (default 0.5)")
    p.add_argument("--modalities", help="comma list from touch,proprioception,vision,vestibular (default: the "
                   "paper's touch,proprioception,vision that every folder has)")  # fmt: skip
    p.add_argument("--neighbours", type=int, help="k of the kNN transfer accuracy (default 1)")
    p.add_argument("--option", action="append", metavar="KEY=VALUE", help="any other analysis option (repeatable), "
                   "e.g. shuffle=circular, k_headline=20, touch_locations=regions")  # fmt: skip
    p.add_argument("--json", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_compare)
    return p

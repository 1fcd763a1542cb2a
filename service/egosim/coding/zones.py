"""TinyTouch's zone names → canonical locations (`egosim.bodymap`), per template and left/right convention.

Facts from shared/reference/touch-coding.md: §1.2 (numbered template, mask boxes), §1.3 (letters since v6.2),
§1.4 (the "new template" with its own numbering), §1.5 (non-body zones), §1.6 (conventions).

A zone name in a file is *raw*: what it means depends on the file. Three readings exist:

* ``anatomical`` — numbered names whose side letter is the anatomical side (≤ 5.5, and the 5.6–6.1
  ``*_export.csv`` where TinyTouch swapped every L/R back);
* ``mirrored`` — numbered names whose side letter is the opposite side (5.6–6.1 per-limb CSVs and
  ``*_export_flipped.csv``); the limbs are mirrored too (``LH`` = right hand);
* ``letters`` — v ≥ 6.2 letters that encode image position, image left = anatomical right (A = left foot).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from egosim.bodymap import canonical_location

ANATOMICAL, MIRRORED, LETTERS = "anatomical", "mirrored", "letters"
CONVENTIONS = (ANATOMICAL, MIRRORED)  # the ones a caller may force (letters are fixed by their table)
DEFAULT, NEW = "default", "new-template"
TEMPLATES = (DEFAULT, NEW)

#: Not self-touch: ground/object boxes, a click off the body, on a line, on nothing. ``RINE`` is ``LINE``
#: after TinyTouch's 5.6–6.1 export swapped every L↔R character.
NON_BODY = frozenset({*(f"BOX{i}" for i in range(1, 7)), "OUTSIDE", "LINE", "RINE", "NN"})

_DEFAULT_FRONT = ("1", "2", "3", "4", "5", "6", "7", "8", "9", "10", "11", "13", "16", "17")
_NEW_FRONT = ("1", "2", "3", "4", "5", "6", "7", "8", "9", "10")
_BACK = ("13", "17")
#: New-template number → canonical (default) number (§1.4). Its thigh (3) is filed as the default's 4
#: (hip/upper thigh), its forearm+elbow (7) as 8, its face incl. mouth and ear (9) as 13: the region is the
#: same either way, only the finer location is a choice (docs/codings.md).
NEW_TO_DEFAULT = {"1": "1", "2": "2", "3": "4", "4": "5", "5": "6", "6": "7", "7": "8", "8": "10", "9": "13", "10": "17"}


def _letter_table(numbers: tuple[str, ...], back: dict[str, tuple[str, str]]) -> dict[str, tuple[str, str]]:
    """letter → (number, anatomical side); pairs run (image right = anatomical left, image left = right)."""
    table: dict[str, tuple[str, str]] = {}
    for i, number in enumerate(numbers):
        table[chr(ord("A") + 2 * i)] = (number, "L")
        table[chr(ord("A") + 2 * i + 1)] = (number, "R")
    table.update(back)
    return table


#: v ≥ 6.2 default template (§1.3): A/B = 1 … U/V = 11, W/X = 13+16 merged (face incl. ear), Y/Z = 17;
#: the back of the head pairs with its front letter (WB with W = left, …).
LETTERS_DEFAULT = _letter_table(
    ("1", "2", "3", "4", "5", "6", "7", "8", "9", "10", "11", "13", "17"),
    {"WB": ("13B", "L"), "XB": ("13B", "R"), "YB": ("17B", "L"), "ZB": ("17B", "R")},
)
#: v ≥ 6.2 new template (§1.4): A/B = 1 … S/T = 10 in *its* numbering, QB/RB = 13B, SB/TB = 17B.
LETTERS_NEW = _letter_table(
    _NEW_FRONT, {"QB": ("13B", "L"), "RB": ("13B", "R"), "SB": ("17B", "L"), "TB": ("17B", "R")}
)
#: Names only one template has: they settle which template a file used.
ONLY_DEFAULT_LETTERS = frozenset({"U", "V", "W", "X", "Y", "Z", "WB", "XB", "YB", "ZB"})
ONLY_NEW_LETTERS = frozenset({"QB", "RB", "SB", "TB"})
ONLY_DEFAULT_NUMBERS = frozenset({"11", "13", "16", "17"})  # front numbers the new template lacks

_NUMBERED = re.compile(r"^(\d{1,2})(B?)([LR])(B?)$")

# Default-template mask geometry (§1.2, native 450×696 diagram pixels) of the files named ``<n>R``; the
# ``<n>L`` masks are their mirror images about the body midline (x ≈ 182: 7R at 319 ↔ 7L at 45).
_MIRROR_X = 364
#: number → (centroid x, y, bbox x0, x1, y0, y1) of the ``R`` file.
_R_MASKS = {
    "1": (232, 639, 204, 259, 613, 665),
    "2": (234, 580, 205, 265, 557, 609),
    "3": (240, 518, 201, 276, 472, 555),
    "4": (233, 460, 190, 276, 426, 500),
    "5": (221, 387, 185, 270, 332, 479),
    "6": (214, 275, 185, 260, 207, 328),
    "7": (319, 428, 294, 342, 396, 460),
    "8": (306, 369, 281, 327, 344, 398),
    "9": (300, 327, 274, 324, 299, 347),
    "10": (269, 283, 247, 306, 230, 329),
    "11": (197, 188, 185, 216, 161, 216),
    "13": (221, 152, 185, 255, 118, 200),
    "16": (261, 139, 251, 270, 118, 161),
    "17": (215, 80, 185, 256, 24, 127),
    "13RB": (387, 155, 359, 427, 120, 207),
    "17RB": (388, 78, 359, 427, 29, 116),
}  # fmt: skip
#: The second back-of-head oval (``13LB``/``17LB``) is not measured in the reference; its centre is taken
#: from the clicks in the shared exports (ZB at x 307–338, ``17LB`` at 324): x ≈ 323, same heights as RB.
#: It is used for writing only, never to judge a file.
_LB_CENTROIDS = {"13LB": (323, 155), "17LB": (323, 78)}
_BOX_TOLERANCE_PX = 4


class ZoneError(ValueError):
    """A zone name the file's template does not have (the reader adds the file and row)."""


@dataclass(frozen=True)
class ZoneReading:
    """How one file's raw zone names become canonical locations."""

    template: str  # DEFAULT | NEW
    convention: str  # ANATOMICAL | MIRRORED | LETTERS

    def decode(self, raw: str) -> str | None:
        """Canonical location, or None for a non-body zone. Raises ZoneError for a name the template lacks."""
        name = raw.strip().upper()
        if name in NON_BODY:
            return None
        if self.convention == LETTERS:
            table = LETTERS_DEFAULT if self.template == DEFAULT else LETTERS_NEW
            if name not in table:
                raise ZoneError(f"unknown zone {raw!r} (the v6.2+ {self._template_words()} letters are "
                                f"{', '.join(table)}; non-body zones {', '.join(sorted(NON_BODY))})")  # fmt: skip
            number, side = table[name]
            if self.template == NEW and number in NEW_TO_DEFAULT:
                number = NEW_TO_DEFAULT[number]
            return canonical_location(f"{number}{side}")
        match = _NUMBERED.match(name)
        if not match or (match.group(2) and match.group(4)):
            raise ZoneError(f"unknown zone {raw!r} (numbered zones look like 5L, 13LB; non-body zones are "
                            f"{', '.join(sorted(NON_BODY))})")  # fmt: skip
        number, back, side = match.group(1), bool(match.group(2) or match.group(4)), match.group(3)
        if self.convention == MIRRORED:
            side = "L" if side == "R" else "R"
        if back:
            if number not in _BACK:
                raise ZoneError(f"unknown zone {raw!r} (the back of the head is 13B or 17B)")
            return canonical_location(f"{number}B{side}")
        front = _DEFAULT_FRONT if self.template == DEFAULT else _NEW_FRONT
        if number not in front:
            raise ZoneError(f"unknown zone {raw!r} (the {self._template_words()} numbers are {', '.join(front)})")
        if self.template == NEW:
            number = NEW_TO_DEFAULT[number]
        return canonical_location(f"{number}{side}")

    def _template_words(self) -> str:
        return "default-template" if self.template == DEFAULT else "new-template"


def is_letter(name: str) -> bool:
    return name.strip().upper().isalpha() and name.strip().upper() not in NON_BODY


def template_from_names(names: set[str]) -> tuple[str | None, str]:
    """(template or None when the names fit both, why). Raises ZoneError for names of both templates."""
    body = {n.strip().upper() for n in names} - NON_BODY
    if not body:
        return None, "no body zones"
    letters = {n for n in body if n.isalpha()}
    if letters and letters != body:
        raise ZoneError(f"the file mixes letter zones ({', '.join(sorted(letters)[:3])}) and numbered ones "
                        f"({', '.join(sorted(body - letters)[:3])})")  # fmt: skip
    if letters:
        default, new = letters & ONLY_DEFAULT_LETTERS, letters & ONLY_NEW_LETTERS
        if default and new:
            raise ZoneError(f"the file mixes default-template letters ({', '.join(sorted(default))}) and "
                            f"new-template ones ({', '.join(sorted(new))})")  # fmt: skip
        if default:
            return DEFAULT, f"zone names only the default template has ({', '.join(sorted(default)[:4])})"
        if new:
            return NEW, f"zone names only the new template has ({', '.join(sorted(new))})"
        return None, "letters A–T only, which both templates have"
    numbers = {m.group(1) for n in body if (m := _NUMBERED.match(n)) and not (m.group(2) or m.group(4))}
    if numbers & ONLY_DEFAULT_NUMBERS:
        return DEFAULT, f"zone numbers only the default template has ({', '.join(sorted(numbers & ONLY_DEFAULT_NUMBERS, key=int))})"
    return None, "zone numbers 1–10 only, which both templates have"


def default_mask(raw: str, swapped: bool) -> str | None:
    """The default template's mask file a raw name was clicked on (``7R``, ``13RB``), or None when unknown.
    `swapped`: the 5.6–6.1 ``*_export.csv`` swapped L/R in names but not in X/Y."""
    name = raw.strip().upper()
    if name in NON_BODY:
        return None
    if name.isalpha():
        if name not in LETTERS_DEFAULT:
            return None
        number, side = LETTERS_DEFAULT[name]
        image_side = "R" if side == "L" else "L"  # first letter of a pair = image right = old R file
        return f"{number[:-1]}{image_side}B" if number.endswith("B") else f"{number}{image_side}"
    match = _NUMBERED.match(name)
    if not match:
        return None
    number, back, side = match.group(1), bool(match.group(2) or match.group(4)), match.group(3)
    if swapped:
        side = "L" if side == "R" else "R"
    return f"{number}{side}B" if back else f"{number}{side}"


def _mask_box(mask: str) -> tuple[int, int, int, int] | None:
    if mask in _R_MASKS:
        return _R_MASKS[mask][2:]
    number, side = mask[:-1], mask[-1]
    if side == "L" and number in _R_MASKS:
        x0, x1, y0, y1 = _R_MASKS[number][2:]
        return _MIRROR_X - x1, _MIRROR_X - x0, y0, y1
    if side == "R" and number in _R_MASKS:
        return _R_MASKS[number][2:]
    return None


def _boxes_of(raw: str, swapped: bool) -> list[tuple[int, int, int, int]]:
    mask = default_mask(raw, swapped)
    if mask is None:
        return []
    if raw.strip().upper() in ("W", "X"):  # 13 + 16 merged
        return [b for m in (mask, mask.replace("13", "16")) if (b := _mask_box(m))]
    box = _mask_box(mask)
    return [box] if box else []


def clicks_in_default_template(clicks: list[tuple[float, float, str]], swapped: bool) -> tuple[int, int]:
    """(clicks inside their zone's default-template mask box, clicks that could be judged)."""
    inside = judged = 0
    for x, y, raw in clicks:
        boxes = _boxes_of(raw, swapped)
        if not boxes:
            continue
        judged += 1
        t = _BOX_TOLERANCE_PX
        if any(x0 - t <= x <= x1 + t and y0 - t <= y <= y1 + t for x0, x1, y0, y1 in boxes):
            inside += 1
    return inside, judged


def letter_of(location: str) -> str:
    """The v ≥ 6.2 default-template letter of a canonical location (ear 16 shares W/X with the face 13)."""
    loc = canonical_location(location)
    number, side = loc[:-1], loc[-1]
    if number == "16":
        number = "13"
    for letter, (n, s) in LETTERS_DEFAULT.items():
        if n == number and s == side:
            return letter
    raise ZoneError(f"location {location!r} has no TinyTouch letter")


def centroid_of(location: str) -> tuple[int, int]:
    """Diagram pixel at the centre of a canonical location's default-template mask, on the image side the
    v ≥ 6.2 convention draws it (anatomical left = image right)."""
    loc = canonical_location(location)
    number, side = loc[:-1], loc[-1]
    if number.endswith("B"):
        mask = f"{number[:-1]}{'R' if side == 'L' else 'L'}B"
        x, y = _R_MASKS[mask][:2] if mask in _R_MASKS else _LB_CENTROIDS[mask]
        return x, y
    x, y = _R_MASKS[number][:2]
    return (x, y) if side == "L" else (_MIRROR_X - x, y)

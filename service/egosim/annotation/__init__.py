"""Behaviour annotation (CONTRACT §8): self-touch and hand regard, detected from an embodiment's replay or
read from expert codings, and compared.

* `episodes`  — the shared records: `Episode` (one touch or hand-regard bout) and `Coding` (a set of them);
* `contacts`  — an embodiment's per-frame contacts (``/touch/contacts``) labelled through its `BodyMap`;
* `events`    — per-frame contact state → touch episodes (hysteresis, gap merging, minimum duration);
* `regard`    — per-frame hand views (``/vision/hands``) → hand-regard episodes;
* `summary`   — distributions, rates, durations, BabyBench scores;
* `compare`   — detected vs coded: distribution distances, event F1, frame-wise κ, time-offset search;
* `figures`   — per-hand bar charts, simulated vs manual (PNG + SVG).

Importers and exporters of manual codings live in `egosim.coding`.
"""

"""What egosim lists without importing the runtime (which needs numpy)."""

from egosim.plugin import Manifest

MANIFEST = Manifest(
    name="stick",
    version="0.1.0",
    runtime="egosim_example_stick.embodiment:StickFigure",
    display_name="Stick figure (example plugin)",
    description="Rigid BODY_25 segments with fixed lengths, posed along the input's bone directions.",
    modalities=("proprioception", "vestibular"),
    # pace: 0 replays as fast as possible; 1.0 replays in real time (session time), e.g. for a live viewer
    # face_touch_m: a wrist closer than this to the nose is annotated as a hand-to-face event
    # hold_until: a path; the replay waits half-way until that file exists (tests stop a job mid-run with it,
    # whatever the machine's speed)
    default_options={"bone_scale": 1.0, "pace": 0.0, "face_touch_m": 0.06, "hold_until": ""},
    api_version=2,  # 2: has a body map (`StickFigure.body_map`); it writes no /touch/contacts (no touch)
)

"""What egosim lists without importing the runtime (which needs numpy)."""

from egosim.plugin import Manifest, Option

MANIFEST = Manifest(
    name="stick",
    version="0.1.0",
    runtime="egosim_example_stick.embodiment:StickFigure",
    display_name="Stick figure (example plugin)",
    description="Rigid BODY_25 segments with fixed lengths, posed along the input's bone directions.",
    modalities=("proprioception", "vestibular"),
    options=(
        Option("bone_scale", 1.0, "multiplies every segment's length (the median of the input's bone lengths)",
               unit="1", exclusive_minimum=0.0, maximum=10.0),
        Option("pace", 0.0, "0 replays as fast as possible; > 0 waits so that each session second takes this many "
               "seconds (1.0: real time, e.g. for a live viewer)", unit="s/s", minimum=0.0, maximum=100.0),
        Option("face_touch_m", 0.06, "a wrist closer than this to the nose is annotated as a hand-to-face event",
               unit="m", minimum=0.0, maximum=10.0),
        Option("hold_until", "", "a file path: the replay waits half-way until that file exists (tests stop a job "
               "mid-run with it, whatever the machine's speed); empty: no wait"),
    ),
    api_version=2,  # 2: has a body map (`StickFigure.body_map`); it writes no /touch/contacts (no touch)
)

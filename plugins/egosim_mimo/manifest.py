"""The `mimo` plugin's manifest: light (imports only egosim.plugin), so the service can list it cheaply."""

from __future__ import annotations

from egosim.plugin import Manifest, Option

_CUTOFF = {"type": ("number", "string"), "choices": ("auto",), "unit": "Hz", "minimum": 0.0, "maximum": 1000.0}

MANIFEST = Manifest(
    name="mimo",
    version="0.1.0",
    runtime="egosim_mimo.runtime:MimoEmbodiment",
    display_name="MIMo-like infant (MuJoCo)",
    description=(
        "A MIMo-like infant built from primitives and resized to the recorded infant (MIMo's 46 DoF, plus a "
        "shoulder girdle and a thorax that bends apart from the lumbar spine: 53 DoF + free root); "
        "sub-millimetre position IK and proprioception, vestibular, touch and binocular vision replay."
    ),
    modalities=("proprioception", "touch", "vision", "vestibular"),
    resizable=True,
    requires=("mujoco", "numpy", "scipy"),
    options=(
        # IK
        Option("smoothing_hz", "auto", "zero-phase low-pass of the joint trajectory after IK: a cutoff, 0 = off, or "
               '"auto": where the motion\'s spectral density falls to the noise\'s (egosim.spectrum; near Nyquist '
               "for motion capture)", **_CUTOFF),
        Option("target_smoothing_hz", "auto", "confidence-weighted penalised least-squares smoothing of the keypoint "
               "targets before IK: the cutoff (gain 1/2) where the detector is fully confident, less confident "
               'stretches smoothed more; 0 = off, "auto" as for smoothing_hz', **_CUTOFF),
        Option("joint_set", "extended", '"extended": MIMo\'s joints + shoulder girdle (elevation, protraction) + '
               'upper trunk freed from the lower (53 DoF); "mimo": MIMo\'s 46 exactly', choices=("extended", "mimo")),
        Option("confidence_weighting", True, "weight each keypoint's IK pull by its detector confidence"),
        Option("resolve_contacts", False, "physically consistent mode: push overlapping body parts apart after IK "
               "(0.3 mm overlap left)"),
        Option("max_iterations", 30, "IK iterations per frame at most", minimum=1, maximum=10_000),
        Option("tolerance_mm", 0.1, "IK stops when no keypoint moves more than this in one iteration", unit="mm",
               minimum=1e-6, maximum=100.0),
        Option("posture_weight", 1e-7, "pull towards the relaxed pose (unobservable joints are held firmly anyway)",
               unit="1", minimum=0.0, maximum=1.0),
        Option("smoothness_weight", 1e-4, "pull towards the previous frame's solution", unit="1", minimum=0.0,
               maximum=1.0),
        # replay
        Option("vision_width", 64, "width of each eye image", unit="px", minimum=8, maximum=2048),
        Option("vision_height", 64, "height of each eye image", unit="px", minimum=8, maximum=2048),
        Option("vision_fov_deg", 60.0, "vertical field of view of each eye", unit="deg", minimum=5.0, maximum=170.0),
        Option("vision_every", 1, "render every n-th frame (vision dominates replay time without a GPU)",
               minimum=1, maximum=10_000),
        Option("world", "nursery", 'the scene the eyes see (egosim.world): "nursery" (a crib when the body stays on '
               'its mattress, else a room\'s floor), "crib", "floor" (a room, toys, a caregiver stand-in), "none" '
               "(the floor plane only; also without the floor)", choices=("nursery", "crib", "floor", "none")),
        Option("fixate", "none", "where the eyes look", choices=("none", "left_hand", "right_hand", "hands")),
        Option("touch_scale", 1.0, "multiplies MIMo's touch-sensor spacings (2 = a quarter of the sensors)",
               unit="1", minimum=0.25, maximum=100.0),
        Option("self_touch_only", False, "ignore contacts with the floor"),
        Option("floor", True, "add a mattress (a floor plane with its compliance) at floor_height_m"),
        Option("floor_height_m", None, "height of the mattress's top in the world frame; null = placed from the "
               "motion (where the lowest point rests; egosim.support)", type="number", nullable=True, unit="m",
               minimum=-100.0, maximum=100.0, aliases=("floor_height",)),
        Option("rest", "height", 'how the body rests on the mattress: "height" (the root\'s height per frame so '
               'that the mattress carries the weight), "tilt" (also roll and pitch up to rest_max_tilt_deg, towards '
               'moment balance), "off"', choices=("height", "tilt", "off")),
        Option("rest_max_tilt_deg", 5.0, 'largest roll or pitch correction with rest "tilt"', unit="deg",
               minimum=0.0, maximum=30.0),
        Option("mattress_stiffness_pa_per_m", 3.0e5, "Winkler modulus of the crib mattress (egosim.support)",
               unit="Pa/m", minimum=1e3, maximum=1e9),
        Option("body_mass_kg", None, "the infant's mass; null = the WHO median weight for the calibration's age",
               type="number", nullable=True, unit="kg", minimum=0.5, maximum=200.0),
    ),
)

"""EMFANT-style musculoskeletal infant: light manifest (imports only egosim.plugin)."""

from __future__ import annotations

from egosim.plugin import Manifest, Option

MANIFEST = Manifest(
    name="emfant",
    version="0.1.0",
    runtime="egosim_emfant.embodiment:EmfantEmbodiment",
    display_name="EMFANT-style musculoskeletal infant (MuJoCo)",
    description=(
        "17 rigid segments, 41 DoF, 162 muscle-tendon units as spatial tendons, joint couplings, ~5,000 skin "
        "sensors, binocular 90° eyes; IK then 1 kHz forward dynamics with joint-space PD tracking"
    ),
    modalities=("proprioception", "touch", "vision", "vestibular"),
    resizable=True,
    requires=("mujoco", "scipy"),
    options=(
        Option("output_rate_hz", None, "rate of the output streams; null = the session's frame rate; up to 1000 "
               "(every physics step)", type="number", nullable=True, unit="Hz", exclusive_minimum=0.0,
               maximum=1000.0),
        Option("muscles", True, "162 muscle actuators (passive during PD tracking); false keeps the tendons only"),
        Option("skin_sensors", 5000, "number of skin sensors; 0 switches the skin off", minimum=0, maximum=50_000),
        Option("self_touch_only", False, "ignore floor contacts in the touch stream"),
        Option("tracker", "engine", '"engine": PD in MuJoCo actuators, Python at control_rate_hz; "python": a '
               "per-step Python loop", choices=("engine", "python")),
        Option("control_rate_hz", 200.0, "engine tracker: how often the reference, gains and feed-forward are "
               "updated (physics stays at 1 kHz)", unit="Hz", minimum=10.0, maximum=1000.0),
        Option("root_assist", "residual",
               '"residual" (default): PD + feed-forward wrench on the free root (holds the body as the data poses '
               'it; reported). "contact" (engine only): a crib mattress placed from the data carries the body, the '
               "reference rests on it, the root's help bounded by root_limit_body_weights. \"auto\": \"contact\" "
               'where the trunk lies (most frames within 45° of horizontal), else "residual". "floor" (engine '
               'only): a mattress moved under the back, bounded help; "pd"; "none"',
               choices=("residual", "contact", "auto", "floor", "pd", "none")),
        Option("root_limit_body_weights", None, '"contact"/"floor": bound per axis on the root force (torque: × '
               'trunk length); null = 0.05 for "contact" (a mean helper force ≤ 0.1 body weight), 0.5 for "floor"',
               type="number", nullable=True, unit="body weights", minimum=0.0, maximum=10.0),
        Option("pd_frequency_hz", 12.0, "natural frequency of the joint-space PD (inertia-scaled)", unit="Hz",
               exclusive_minimum=0.0, maximum=100.0),
        Option("pd_damping_ratio", 1.0, "damping ratio of the joint-space PD (1 = critically damped)", unit="1",
               minimum=0.0, maximum=10.0),
        Option("smoothing_hz", "auto", "zero-phase low-pass of the IK trajectory before tracking (as MIMo's "
               'smoothing_hz): a cutoff, 0 or null = off, or "auto": where the session\'s motion falls to its noise '
               "(egosim.spectrum)", type=("number", "string"), choices=("auto",), nullable=True, unit="Hz",
               minimum=0.0, maximum=1000.0, aliases=("reference_lowpass_hz",)),
        Option("max_iterations", 12, "IK iterations per frame at most (warm-started from the previous frame)",
               minimum=1, maximum=1000, aliases=("ik_iterations",)),
        Option("separate_body_parts", True, "move limbs and neck so that no two body parts of the reference overlap "
               "by more than 0.5 mm (light touch); otherwise the PD pushes an arm into the head with the tracker's "
               "stiffness"),
        Option("rhythms", False, "couple the thorax to the lumbar spine and each shoulder girdle to its arm's "
               "abduction (EMFANT's rhythms: how people move on average); false lets a person's own shrugs and "
               "thoracic bends through"),
        Option("register_landmarks", True, "fit shoulder height and face/foot keypoint sites to the data first"),
        Option("floor_height_m", None, 'null: "contact" places a crib mattress from the data, the other modes a '
               "rigid floor just below the lowest body point over the whole IK trajectory; a number: a rigid floor "
               "at that height (no mattress)", type="number", nullable=True, unit="m", minimum=-100.0,
               maximum=100.0, aliases=("floor_height",)),
        Option("vision_width", 64, "width of each eye image (90° vertical field of view)", unit="px", minimum=8,
               maximum=1000, aliases=("vision_size",)),
        Option("vision_height", 64, "height of each eye image", unit="px", minimum=8, maximum=1000,
               aliases=("vision_size",)),
        Option("vision_rate_hz", None, "rate of the eye images; null = the output rate", type="number",
               nullable=True, unit="Hz", exclusive_minimum=0.0, maximum=1000.0),
        Option("world", "nursery", 'the scene the eyes see (egosim.world): "nursery" (a crib when the body stays on '
               'its mattress, else a room\'s floor), "crib", "floor" (a room, toys, a caregiver stand-in), "none" '
               "(the floor and mattress only)", choices=("nursery", "crib", "floor", "none")),
    ),
)

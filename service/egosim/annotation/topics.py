"""The MCAP topics behaviour annotation writes (CONTRACT §7/§8). Standard library only: the service reads these
names without importing the annotation code (numpy)."""

CONTACT_STATE_TOPIC = "/annotations/contact_state"  # per frame: which limb touches which location
REGARD_STATE_TOPIC = "/annotations/regard_state"  # per frame: which hand is regarded
TOUCH_EVENTS_TOPIC = "/annotations/self_touch"  # one message per touch episode, at its onset
REGARD_EVENTS_TOPIC = "/annotations/hand_regard"  # one message per hand-regard episode
BEHAVIOUR_TOPICS = (CONTACT_STATE_TOPIC, REGARD_STATE_TOPIC, TOUCH_EVENTS_TOPIC, REGARD_EVENTS_TOPIC)

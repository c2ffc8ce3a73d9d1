"""The terms: trial outcomes, grasp modes, protocols, phases and push directions, as string enums and the
fixed sets built from them (each defined here once).

They are `StrEnum`s, so they compare equal to (and serialise as) the plain strings that files carry:
`Outcome.GOOD == "good"`, and `json.dumps(Outcome.GOOD)` writes `"good"`.
"""

from __future__ import annotations

from enum import StrEnum


class Outcome(StrEnum):
    """The outcome of one trial, in the order reports list them (squeezed_out last, so that the outcome codes
    of files written before it keep their values)."""

    GOOD = "good"
    DISCOVERY = "discovery"
    BAD = "bad"
    FALL = "fall"
    NO_CONTACT = "no_contact"
    COLLISION = "collision"
    UNSTABLE = "unstable"
    SQUEEZED_OUT = "squeezed_out"
    """The closing fingers touched the part and pushed it out of the hand before the lift: a grasp that fails
    (never `no_contact`, which is "never touched by both"). Only the `default` protocol tells it apart."""

    @property
    def is_grasp(self) -> bool:
        """True for the outcomes that `grasps.xml` stores (good and discovery): GRASP_OUTCOMES."""
        return self in GRASP_OUTCOMES


class Mode(StrEnum):
    """Where the fingers are: around the material (outer) or inside a hole pressing outwards (inner)."""

    OUTER = "outer"
    INNER = "inner"


class SamplingMode(StrEnum):
    """Which candidates the sampler makes: one mode, or both."""

    OUTER = "outer"
    INNER = "inner"
    BOTH = "both"


class Protocol(StrEnum):
    """Trial protocol presets (docs/design.md §5): what physics and which rules make a label."""

    DEFAULT = "default"
    """The credible protocol: pair friction, torsional friction, pushes in the label, outcome rules v2."""
    PAPER = "paper"
    """PBSS-GPD as graspstudio first ran it (close, lift 10 cm, hold; the score of §6 alone), bit for bit."""


class Phase(StrEnum):
    """The phases of a trial, in order."""

    PLACE = "place"
    CLOSE = "close"
    SETTLE = "settle"
    LIFT = "lift"
    HOLD = "hold"
    DISTURB = "disturb"
    DONE = "done"


class GraspKind(StrEnum):
    """How a grasp in grasps.xml came to be."""

    VALIDATED = "validated"
    """A `good` candidate, stored at its commanded pose."""
    DISCOVERED = "discovered"
    """A `discovery`, stored at the pose it settled into."""
    MANUAL = "manual"
    """Authored by hand (ground truth)."""


GRASP_OUTCOMES: frozenset[Outcome] = frozenset({Outcome.GOOD, Outcome.DISCOVERY})
"""The outcomes a label calls a grasp (held): what grasps.xml stores, what exports and audits count as held."""
SCORED_OUTCOMES: frozenset[Outcome] = frozenset({Outcome.GOOD, Outcome.DISCOVERY, Outcome.BAD})
"""The outcomes of a trial that reached the end of the hold and was scored."""
DISTURB_DIRECTIONS: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z")
"""The six push directions of the disturbance test, in g_ref axes, in the order they are applied."""
DISTURB_AXES: tuple[tuple[float, float, float], ...] = (
    (1.0, 0.0, 0.0),
    (-1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, -1.0, 0.0),
    (0.0, 0.0, 1.0),
    (0.0, 0.0, -1.0),
)
"""The unit vector in g_ref of each push direction (DISTURB_DIRECTIONS order)."""

# The same lists as plain strings, for messages, argparse choices and file checks.
OUTCOMES: tuple[str, ...] = tuple(o.value for o in Outcome)
MODES: tuple[str, ...] = tuple(m.value for m in Mode)
SAMPLING_MODES: tuple[str, ...] = tuple(m.value for m in SamplingMode)
PROTOCOLS: tuple[str, ...] = tuple(p.value for p in Protocol)
GRASP_KINDS: tuple[str, ...] = tuple(k.value for k in GraspKind)

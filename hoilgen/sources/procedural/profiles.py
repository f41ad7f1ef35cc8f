"""The procedural profiles: one per pre-training dataset, plus ``road`` for street interactions.

A profile gives a dataset's character to the generator: the body family its release uses (the
frames themselves always use the open SMPL-family body), its subjects (sex of each; shapes are
drawn per subject), its objects as procedural meshes of realistic size, the interactions it
records (actions with the objects they take and their shares), and its frame rate. Figures
marked "assumed" are not published by the dataset and were chosen to be plausible.

Object sizes (depth x width x height, metres; the user stands at -x, see
:mod:`hoilgen.objects`) follow typical real objects of each kind: BEHAVE's boxes span tiny
(0.18 x 0.26 x 0.14) to large (0.44 x 0.58 x 0.42), its chairs have 0.45-0.48 m seats, its
yoga ball is 0.65 m across; every size is in the table of each profile below and is checked by
the tests against the built meshes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from types import MappingProxyType

import numpy as np

from hoilgen.objects import ObjectAsset
from hoilgen.seeding import rng as seeded_rng
from hoilgen.sources.procedural import furniture as fu
from hoilgen.sources.procedural import props as pr
from hoilgen.sources.procedural import vehicles as ve


@dataclass(frozen=True)
class Activity:
    """One kind of sequence: an action, the objects it may take (none: human only), its share of
    the profile's sequences and its duration range in seconds."""

    action: str
    objects: tuple[str, ...] = ()
    weight: float = 1.0
    duration: tuple[float, float] = (3.0, 6.0)


@dataclass(frozen=True)
class Profile:
    """A dataset's character (see the module docstring).

    ``added`` are activities added after the profile's first ones: each takes its ``weight`` as
    a share (in [0, 1]) of all sequences, decided from a stream of its own, so that adding one
    leaves every other sequence exactly as it was (see ``ProceduralSource.plan``).
    """

    name: str
    title: str
    fps: float
    family: str
    subjects: tuple[str, ...]
    objects: Mapping[str, Callable[[], ObjectAsset]]
    activities: tuple[Activity, ...]
    notes: str = ""
    added: tuple[Activity, ...] = ()

    def __post_init__(self) -> None:
        for activity in self.activities + self.added:
            unknown = set(activity.objects) - set(self.objects)
            if unknown:
                raise ValueError(f"profile {self.name}: activity {activity.action} names unknown objects {sorted(unknown)}")
        shares = [a.weight for a in self.added]
        if any(w < 0 for w in shares) or sum(shares) > 1.0:
            raise ValueError(f"profile {self.name}: added activities need shares in [0, 1] summing to at most 1")

    @property
    def actions(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(a.action for a in self.activities + self.added))


def _table(entries: dict[str, Callable[[], ObjectAsset]]) -> Mapping[str, Callable[[], ObjectAsset]]:
    return MappingProxyType(dict(entries))


# ------------------------------------------------------------------------------------------------
# BEHAVE: 8 subjects (Sub01-05 male, Sub06-08 female), 20 objects, SMPL-H fits, 30 fps release.

BEHAVE_OBJECTS = _table({
    "backpack": partial(pr.backpack, "backpack", (0.21, 0.32, 0.48)),
    "basketball": partial(pr.ball, "basketball", 0.24),
    "boxlarge": partial(pr.carton, "boxlarge", (0.44, 0.58, 0.42)),
    "boxlong": partial(pr.carton, "boxlong", (0.26, 0.90, 0.26)),
    "boxmedium": partial(pr.carton, "boxmedium", (0.36, 0.46, 0.34)),
    "boxsmall": partial(pr.carton, "boxsmall", (0.27, 0.36, 0.24)),
    "boxtiny": partial(pr.carton, "boxtiny", (0.18, 0.26, 0.14)),
    "chairblack": partial(fu.chair, "chairblack", fu.ChairDesign(
        seat_height=0.48, seat_width=0.50, seat_depth=0.47, seat_thickness=0.08, back_height=0.55,
        back_recline=0.20, back_thickness=0.06, arms=True, arm_height=0.20, base="star")),
    "chairwood": partial(fu.chair, "chairwood", fu.ChairDesign(
        seat_height=0.45, seat_width=0.42, seat_depth=0.40, back_height=0.42, back_recline=0.12, leg_radius=0.017)),
    "keyboard": partial(pr.keyboard, "keyboard", (0.14, 0.44, 0.03)),
    "monitor": partial(pr.monitor, "monitor", (0.055, 0.55, 0.34)),
    "plasticcontainer": partial(pr.lidded_container, "plasticcontainer", (0.40, 0.58, 0.32)),
    "stool": partial(fu.stool, "stool", 0.45, 0.34),
    "suitcase": partial(pr.suitcase, "suitcase", (0.26, 0.42, 0.68)),
    "table": partial(fu.table, "table", (0.80, 0.80, 0.72)),
    "tablesmall": partial(fu.table, "tablesmall", (0.45, 0.60, 0.46)),
    "toolbox": partial(pr.toolbox, "toolbox", (0.22, 0.45, 0.27)),
    "trashbin": partial(pr.open_bin, "trashbin", 0.30, 0.26, 0.40),
    "yogaball": partial(pr.ball, "yogaball", 0.65),
    "yogamat": partial(pr.rolled_mat, "yogamat", 0.61, 0.13),
})
_BEHAVE_HELD = ("boxmedium", "boxsmall", "boxtiny", "boxlarge", "boxlong", "plasticcontainer", "monitor", "keyboard",
                "trashbin", "basketball", "toolbox", "stool", "yogamat", "chairwood")
BEHAVE = Profile(
    name="behave",
    title="BEHAVE (Bhatnagar et al. 2022): people moving, lifting, carrying and sitting on 20 everyday objects",
    fps=30.0,
    family="smplh",
    subjects=("male",) * 5 + ("female",) * 3,
    objects=BEHAVE_OBJECTS,
    activities=(
        Activity("lift", tuple(o for o in _BEHAVE_HELD if o != "keyboard") + ("suitcase",), 3.0, (4.0, 7.0)),
        Activity("carry", _BEHAVE_HELD, 3.0, (4.0, 7.0)),
        Activity("carry_side", ("suitcase", "toolbox", "backpack"), 1.5, (4.0, 7.0)),
        Activity("wear", ("backpack",), 0.7, (4.0, 7.0)),
        Activity("push", ("table", "tablesmall", "chairwood", "chairblack", "suitcase"), 2.0, (4.0, 7.0)),
        Activity("pull", ("table", "tablesmall", "chairwood", "chairblack", "suitcase"), 1.5, (4.0, 7.0)),
        Activity("sit", ("chairblack", "chairwood", "stool", "boxlarge"), 2.5, (5.0, 9.0)),
        Activity("overhead", ("boxsmall", "boxtiny", "basketball", "yogaball", "boxmedium"), 1.0, (3.0, 5.0)),
        Activity("kick", ("basketball", "yogaball"), 0.5, (2.0, 4.0)),
    ),
    notes="frames at the 30 fps release rate; chairs and tables are pushed and pulled as well as sat on / moved; "
          "4 % of sequences lean on a wall (human only, the wall placed where they lean)",
    added=(Activity("lean_wall", (), 0.04, (5.0, 9.0)),),
)

# ------------------------------------------------------------------------------------------------
# CHAIRS: 46 subjects, 81 articulated chairs, SMPL-X, seated interactions (frame rate assumed 30).

CHAIR_DESIGNS = 81


def chair_design(index: int) -> fu.ChairDesign:
    """The ``index``-th CHAIRS-style design: dimensions drawn from a fixed stream per index."""
    g = seeded_rng(0, "chairs", f"design-{index:03d}")
    base = str(g.choice(["legs", "star", "sled"], p=[0.45, 0.4, 0.15]))
    office = base == "star"
    return fu.ChairDesign(
        seat_height=float(g.uniform(0.42, 0.50) if not office else g.uniform(0.44, 0.52)),
        seat_width=float(g.uniform(0.40, 0.54)),
        seat_depth=float(g.uniform(0.38, 0.50)),
        seat_thickness=float(g.uniform(0.03, 0.09)),
        back_height=float(g.uniform(0.30, 0.62)),
        back_recline=float(g.uniform(0.05, 0.30)),
        back_thickness=float(g.uniform(0.025, 0.07)),
        arms=bool(g.random() < (0.6 if office else 0.3)),
        arm_height=float(g.uniform(0.18, 0.25)),
        base=base,
        leg_radius=float(g.uniform(0.012, 0.022)),
        headrest=bool(office and g.random() < 0.3),
        footrest=bool(g.random() < 0.08),
    )


def _chairs_objects() -> Mapping[str, Callable[[], ObjectAsset]]:
    return _table({
        f"chair{i:03d}": partial(fu.chair, f"chair{i:03d}", chair_design(i), "chair", True) for i in range(CHAIR_DESIGNS)
    })


CHAIRS_OBJECTS = _chairs_objects()
_ALL_CHAIRS = tuple(CHAIRS_OBJECTS)
CHAIRS = Profile(
    name="chairs",
    title="CHAIRS (Jiang et al. 2023): whole-body interactions with 81 articulated chairs",
    fps=30.0,
    family="smplx",
    subjects=("male", "female") * 23,
    objects=CHAIRS_OBJECTS,
    activities=(
        Activity("sit", _ALL_CHAIRS, 5.0, (5.0, 9.0)),
        Activity("sit_recline", _ALL_CHAIRS, 2.0, (5.0, 9.0)),
        Activity("sit_swivel", _ALL_CHAIRS, 1.0, (4.0, 7.0)),
        Activity("push", _ALL_CHAIRS, 1.0, (4.0, 7.0)),
        Activity("pull", _ALL_CHAIRS, 1.0, (4.0, 7.0)),
        Activity("lift", _ALL_CHAIRS, 0.5, (4.0, 7.0)),
    ),
    notes="seven CHAIRS parts (head, back, arms, seat, base, footrest); frame rate assumed",
)

# ------------------------------------------------------------------------------------------------
# HODome (NeuralDome): 10 subjects, 23 household / hand-held objects, about 60 fps.

HODOME_OBJECTS = _table({
    "baseballbat": partial(pr.bat, "baseballbat", 0.84, 0.066),
    "basketball": partial(pr.ball, "basketball", 0.24),
    "book": partial(pr.book, "book", (0.17, 0.24, 0.035)),
    "bottle": partial(pr.bottle, "bottle", 0.25, 0.07),
    "box": partial(pr.carton, "box", (0.35, 0.45, 0.30)),
    "broom": partial(pr.stick_tool, "broom", "broom", 1.20, (0.08, 0.30, 0.10)),
    "bucket": partial(pr.bucket, "bucket"),
    "chair": partial(fu.chair, "chair", fu.ChairDesign(seat_height=0.45, back_height=0.40)),
    "cup": partial(pr.cup, "cup", 0.10, 0.085),
    "desk": partial(fu.table, "desk", (0.60, 1.10, 0.75), 0.03, "table"),
    "dumbbell": partial(pr.dumbbell, "dumbbell", 0.36, 0.18),
    "football": partial(pr.ball, "football", 0.22),
    "kettle": partial(pr.kettle, "kettle"),
    "laptop": partial(pr.laptop, "laptop", (0.23, 0.33, 0.018)),
    "monitor": partial(pr.monitor, "monitor", (0.05, 0.60, 0.36)),
    "skateboard": partial(ve.skateboard, "skateboard", 0.80, 0.21),
    "stool": partial(fu.stool, "stool", 0.46, 0.32),
    "suitcase": partial(pr.suitcase, "suitcase", (0.25, 0.40, 0.62)),
    "tennisracket": partial(pr.racket, "tennisracket", 0.685, (0.25, 0.32)),
    "trashcan": partial(pr.open_bin, "trashcan", 0.32, 0.28, 0.45),
    "umbrella": partial(pr.umbrella, "umbrella", 1.0, 0.88),
    "backpack": partial(pr.backpack, "backpack", (0.20, 0.30, 0.45)),
    "yogamat": partial(pr.rolled_mat, "yogamat", 0.61, 0.13),
})
HODOME = Profile(
    name="hodome",
    title="HODome / NeuralDome (Zhang et al. 2023): dome captures with household and hand-held objects",
    fps=60.0,
    family="smplh",
    subjects=("male",) * 5 + ("female",) * 5,
    objects=HODOME_OBJECTS,
    activities=(
        Activity("lift", ("box", "bucket", "suitcase", "trashcan", "basketball", "monitor", "yogamat"), 2.0, (4.0, 7.0)),
        Activity("carry", ("box", "trashcan", "basketball", "laptop", "monitor", "yogamat", "chair", "stool"), 2.0, (4.0, 7.0)),
        Activity("carry_side", ("bucket", "suitcase", "kettle", "dumbbell", "backpack"), 1.5, (4.0, 7.0)),
        Activity("sit", ("chair", "stool"), 1.5, (5.0, 8.0)),
        Activity("swing", ("baseballbat", "tennisracket"), 1.0, (3.0, 5.0)),
        Activity("drink", ("bottle", "cup"), 1.0, (3.0, 6.0)),
        Activity("sweep", ("broom",), 0.7, (4.0, 7.0)),
        Activity("umbrella", ("umbrella",), 0.7, (4.0, 7.0)),
        Activity("kick", ("football", "basketball"), 0.7, (2.0, 4.0)),
        Activity("ride_skateboard", ("skateboard",), 0.7, (4.0, 7.0)),
        Activity("push", ("desk", "chair"), 0.8, (4.0, 7.0)),
        Activity("lean_table", ("desk",), 0.5, (3.0, 6.0)),
        Activity("wear", ("backpack",), 0.4, (4.0, 7.0)),
    ),
    notes="object names are of HODome's kinds, not its release's file names; ~60 fps; "
          "4 % of sequences lean on a wall (human only, the wall placed where they lean)",
    added=(Activity("lean_wall", (), 0.04, (5.0, 9.0)),),
)

# ------------------------------------------------------------------------------------------------
# OMOMO: 17 subjects, 15 objects, SMPL-X, 30 fps; full-body manipulation of large household objects.

OMOMO_OBJECTS = _table({
    "clothesstand": partial(fu.pole_stand, "clothesstand", "clothesstand", 1.75, 0.28, "hooks"),
    "floorlamp": partial(fu.pole_stand, "floorlamp", "floorlamp", 1.60, 0.20, "shade"),
    "largebox": partial(pr.carton, "largebox", (0.45, 0.62, 0.45)),
    "largetable": partial(fu.table, "largetable", (0.75, 1.30, 0.75)),
    "monitor": partial(pr.monitor, "monitor", (0.055, 0.55, 0.34)),
    "mop": partial(pr.stick_tool, "mop", "mop", 1.25, (0.14, 0.36, 0.06)),
    "plasticbox": partial(pr.lidded_container, "plasticbox", (0.36, 0.52, 0.30)),
    "smallbox": partial(pr.carton, "smallbox", (0.28, 0.36, 0.25)),
    "smalltable": partial(fu.table, "smalltable", (0.45, 0.60, 0.50)),
    "suitcase": partial(pr.suitcase, "suitcase", (0.26, 0.42, 0.68)),
    "trashcan": partial(pr.open_bin, "trashcan", 0.34, 0.30, 0.55),
    "tripod": partial(fu.tripod, "tripod", 1.45, 0.42),
    "vacuum": partial(pr.stick_tool, "vacuum", "vacuum", 1.10, (0.24, 0.28, 0.08)),
    "whitechair": partial(fu.chair, "whitechair", fu.ChairDesign(
        seat_height=0.44, seat_width=0.46, seat_depth=0.44, seat_thickness=0.04, back_height=0.40, back_recline=0.22,
        arms=True, arm_height=0.20, leg_radius=0.02)),
    "woodchair": partial(fu.chair, "woodchair", fu.ChairDesign(seat_height=0.46, back_height=0.45, back_recline=0.10)),
})
OMOMO = Profile(
    name="omomo",
    title="OMOMO (Li et al. 2023): full-body manipulation of 15 household objects",
    fps=30.0,
    family="smplx",
    subjects=("male",) * 9 + ("female",) * 8,
    objects=OMOMO_OBJECTS,
    activities=(
        Activity("lift", ("largebox", "plasticbox", "smallbox", "monitor", "trashcan", "suitcase", "smalltable",
                          "whitechair", "woodchair"), 3.0, (4.0, 7.0)),
        Activity("carry", ("largebox", "plasticbox", "smallbox", "monitor", "trashcan", "smalltable", "whitechair",
                           "woodchair"), 3.0, (4.0, 7.0)),
        Activity("carry_pole", ("clothesstand", "floorlamp", "tripod"), 1.5, (4.0, 7.0)),
        Activity("push", ("largetable", "smalltable", "largebox", "whitechair", "woodchair", "trashcan", "suitcase"), 2.0, (4.0, 7.0)),
        Activity("pull", ("largetable", "smalltable", "whitechair", "woodchair", "trashcan", "suitcase"), 1.5, (4.0, 7.0)),
        Activity("sweep", ("mop", "vacuum"), 1.0, (4.0, 7.0)),
        Activity("carry_side", ("suitcase",), 0.5, (4.0, 7.0)),
    ),
    notes="OMOMO's 15 objects by name; the instructions (103) are covered by lifting, carrying, pushing, pulling, sweeping",
)

# ------------------------------------------------------------------------------------------------
# InterCap: 10 subjects, 10 objects, SMPL-X, 30 fps (Azure Kinect); whole-body interactions.

INTERCAP_OBJECTS = _table({
    "suitcase": partial(pr.suitcase, "suitcase", (0.24, 0.40, 0.60)),
    "skateboard": partial(ve.skateboard, "skateboard", 0.80, 0.21),
    "football": partial(pr.ball, "football", 0.22),
    "umbrella": partial(pr.umbrella, "umbrella", 1.0, 0.88),
    "tennisracket": partial(pr.racket, "tennisracket", 0.685, (0.25, 0.32)),
    "toolbox": partial(pr.toolbox, "toolbox", (0.22, 0.45, 0.27)),
    "chair": partial(fu.chair, "chair", fu.ChairDesign(seat_height=0.45, seat_width=0.44, back_height=0.42)),
    "bottle": partial(pr.bottle, "bottle", 0.25, 0.07),
    "cup": partial(pr.cup, "cup", 0.10, 0.085),
    "stool": partial(fu.stool, "stool", 0.45, 0.34),
})
INTERCAP = Profile(
    name="intercap",
    title="InterCap (Huang et al. 2024): whole-body interactions with 10 objects, incl. skateboards and umbrellas",
    fps=30.0,
    family="smplx",
    subjects=("male",) * 6 + ("female",) * 4,
    objects=INTERCAP_OBJECTS,
    activities=(
        Activity("carry_side", ("suitcase", "toolbox"), 1.5, (4.0, 7.0)),
        Activity("lift", ("suitcase", "toolbox", "football", "stool", "chair"), 1.5, (4.0, 7.0)),
        Activity("ride_skateboard", ("skateboard",), 1.5, (4.0, 7.0)),
        Activity("kick", ("football",), 1.0, (2.0, 4.0)),
        Activity("umbrella", ("umbrella",), 1.5, (4.0, 7.0)),
        Activity("swing", ("tennisracket",), 1.0, (3.0, 5.0)),
        Activity("sit", ("chair", "stool"), 1.5, (5.0, 8.0)),
        Activity("drink", ("bottle", "cup"), 1.0, (3.0, 6.0)),
    ),
    notes="object kinds of InterCap's ten (suitcase, skateboard, football, umbrella, racket, toolbox, chair, bottle, cup, stool)",
)

# ------------------------------------------------------------------------------------------------
# road: what the five datasets lack and LiDAR users meet on streets (no real release; 10 fps = a
# typical spinning LiDAR's frame rate).

ROAD_OBJECTS = _table({
    "bicycle": partial(ve.bicycle, "bicycle", ve.BicycleDesign()),
    "bicycle_small": partial(ve.bicycle, "bicycle_small", ve.BicycleDesign(
        wheel_radius=0.33, wheelbase=1.01, seat_tube_length=0.44, bar_height=0.96, saddle_height=0.84)),
    "bicycle_large": partial(ve.bicycle, "bicycle_large", ve.BicycleDesign(
        wheelbase=1.10, seat_tube_length=0.56, bar_height=1.09, saddle_height=0.99)),
    "escooter": partial(ve.escooter, "escooter", 0.55, 1.05),
    "umbrella": partial(pr.umbrella, "umbrella", 1.0, 0.88),
    "stroller": partial(ve.stroller, "stroller"),
    "trolley": partial(ve.shopping_trolley, "trolley"),
    "suitcase": partial(pr.suitcase, "suitcase", (0.26, 0.40, 0.66)),
    "shoppingbag": partial(pr.tote_bag, "shoppingbag", (0.14, 0.38, 0.62)),
    "handbag": partial(pr.tote_bag, "handbag", (0.12, 0.30, 0.40), "bag"),
    "backpack": partial(pr.backpack, "backpack", (0.21, 0.32, 0.48)),
})
ROAD = Profile(
    name="road",
    title="street interactions: cycling, e-scooters, umbrellas, strollers, trolleys, luggage and bags (no real counterpart)",
    fps=10.0,
    family="smpl",
    subjects=("male", "female") * 20,
    objects=ROAD_OBJECTS,
    activities=(
        Activity("ride_bicycle", ("bicycle", "bicycle_small", "bicycle_large"), 3.0, (4.0, 8.0)),
        Activity("ride_scooter", ("escooter",), 1.5, (4.0, 8.0)),
        Activity("umbrella", ("umbrella",), 1.5, (4.0, 8.0)),
        Activity("push_cart", ("stroller", "trolley"), 1.5, (4.0, 8.0)),
        Activity("drag", ("suitcase",), 1.5, (4.0, 8.0)),
        Activity("carry_side", ("shoppingbag", "handbag", "suitcase"), 1.5, (4.0, 8.0)),
        Activity("wear", ("backpack",), 1.0, (4.0, 8.0)),
        Activity("walk", (), 1.0, (4.0, 8.0)),
        Activity("stand", (), 0.5, (3.0, 6.0)),
    ),
    notes="no dataset behind it: the paper names cycling as missing from the five; 10 fps like a spinning LiDAR; "
          "6 % of sequences wait leaning on a wall (the wall placed where they lean)",
    added=(Activity("lean_wall", (), 0.06, (5.0, 10.0)),),
)

PROFILES: Mapping[str, Profile] = MappingProxyType({p.name: p for p in (BEHAVE, CHAIRS, HODOME, OMOMO, INTERCAP, ROAD)})
# The paper's pre-training mixture (Sec. 4.1): BEHAVE, CHAIRS, HODome, OMOMO, InterCap sampled 1 : 40 : 30 : 1 : 1.
MIX_RATIOS: Mapping[str, int] = MappingProxyType({"behave": 1, "chairs": 40, "hodome": 30, "omomo": 1, "intercap": 1})


def activity_shares(profile: Profile) -> np.ndarray:
    """The activities' shares of a profile's sequences (sum 1)."""
    w = np.array([a.weight for a in profile.activities], dtype=np.float64)
    return w / w.sum()

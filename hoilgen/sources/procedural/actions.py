"""The action library: every interaction the procedural profiles can make, by name.

An action is a function of a :class:`~staging.Setting` (subject, object, frame rate, length,
random stream) returning a realised :class:`~compose.Motion`; the profiles name them in their
activities. The actions live in modules by kind: on foot (:mod:`.locomotion`), with the hands
(:mod:`.manipulation`), seated (:mod:`.seating`), riding (:mod:`.riding`) and leaning on a wall
(:mod:`.leaning`). An action that needs a wall names, in :data:`WALLS`, how its wall is drawn:
the source asks placement for that wall and hands it to the action.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np

from hoilgen.sources.base import WallHint
from hoilgen.sources.procedural import leaning, locomotion, manipulation, riding, seating
from hoilgen.sources.procedural.compose import Motion
from hoilgen.sources.procedural.staging import Setting

ACTIONS: Mapping[str, Callable[[Setting], Motion]] = MappingProxyType({
    "stand": locomotion.stand,
    "walk": locomotion.walk,
    "carry_side": locomotion.carry_side,
    "wear": locomotion.wear,
    "umbrella": locomotion.umbrella,
    "drag": locomotion.drag,
    "push_cart": locomotion.push_cart,
    "lift": manipulation.lift,
    "carry": manipulation.carry,
    "overhead": manipulation.overhead,
    "push": manipulation.push,
    "pull": manipulation.pull,
    "carry_pole": manipulation.carry_pole,
    "sweep": manipulation.sweep,
    "lean_table": manipulation.lean_table,
    "swing": manipulation.swing,
    "drink": manipulation.drink,
    "kick": manipulation.kick,
    "sit": seating.sit,
    "sit_recline": seating.sit_recline,
    "sit_swivel": seating.sit_swivel,
    "ride_bicycle": riding.ride_bicycle,
    "ride_scooter": riding.ride_scooter,
    "ride_skateboard": riding.ride_skateboard,
    "lean_wall": leaning.lean_wall,
})

# The actions that need a wall, and how each draws it (from the sequence's plan stream).
WALLS: Mapping[str, Callable[[np.random.Generator], WallHint]] = MappingProxyType({
    "lean_wall": leaning.wall_for,
})

# What each action is, in a few words (``hoilgen datasets``).
DESCRIPTIONS: Mapping[str, str] = MappingProxyType({
    name: (fn.__doc__ or "").strip().split("\n")[0].rstrip(".") for name, fn in ACTIONS.items()
})

# The object spots each action puts the body on ("seat" is satisfied by "top" as well).
REQUIRED_SPOTS: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "stand": (), "walk": (),
    "carry_side": ("handle",), "wear": ("wear",), "umbrella": ("handle",), "drag": ("pull",),
    "push_cart": ("handlebar_left", "handlebar_right"),
    "lift": ("grip_left", "grip_right"), "carry": ("grip_left", "grip_right"), "overhead": ("grip_left", "grip_right"),
    "push": ("push_left", "push_right"), "pull": ("push_left", "push_right"),
    "carry_pole": ("grip_left", "grip_right"), "sweep": ("grip_left", "grip_right"), "lean_table": ("lean_left", "lean_right"),
    "swing": ("handle",), "drink": ("handle", "top"), "kick": ("kick",),
    "sit": ("seat",), "sit_recline": ("seat", "backrest"), "sit_swivel": ("seat",),
    "ride_bicycle": ("seat", "handlebar_left", "handlebar_right", "pedal_left", "pedal_right"),
    "ride_scooter": ("deck_front", "deck_rear", "handlebar_left", "handlebar_right"),
    "ride_skateboard": ("deck_front", "deck_rear"),
    "lean_wall": (),
})

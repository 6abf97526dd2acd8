"""The hand's collisions with itself (docs/physics.md, "The hand's own collisions").

ODE, which the thesis used, collided every pair of bodies not joined by a joint (the thesis,
section 3.2, cut its palm from 12 slots to 5 because blocks of neighbouring fingers collided).
`physics.self_contacts` gives the superset the same pairs:

- **block-palm** for every block not hinged to the palm (depth 1 and 2). A depth-0 block is
  hinged to the palm on its rim and turns in its slot's notch there, as the printed palm's slot
  between its two lugs (printing.py): ODE did not collide the two, nor does MuJoCo a parent with
  its child, and with the hinge on the palm's underside any closing at all would press the
  block's inner top edge into a notchless palm;
- **block-block** between blocks of different fingers, and between the depth-0 and depth-2
  blocks of one finger (neighbours in a finger share a hinge).

Of these 105 candidate pairs, `reachable_pairs` keeps the 95 that the joint ranges let meet
(`reach.derive`: hinge angles over their ranges, blocks over their size bounds, 20,000 poses; a
pair kept if its geoms come within 5 mm): a depth-2 block never reaches the palm (its parent turns
at most 30 deg from its grandparent) and the depth-0 and depth-2 blocks of one finger never meet.
A pair that cannot meet costs a collision test a step and changes nothing.
"""

from __future__ import annotations

import itertools

import numpy as np

from .config import Config, WorldConfig
from .types import MAX_DEPTH, N_SLOTS

PALM = None  # the second member of a block-palm pair

Block = tuple[int, int]  # (slot, depth)


def candidate_pairs() -> tuple[tuple[Block, Block | None], ...]:
    """Every pair of the hand's own parts that ODE would collide: (block, block) or
    (block, PALM), slot-major."""
    blocks = [(s, d) for s in range(N_SLOTS) for d in range(MAX_DEPTH)]
    palm = [(b, PALM) for b in blocks if b[1] > 0]
    bb = [(a, b) for a, b in itertools.combinations(blocks, 2)
          if a[0] != b[0] or abs(a[1] - b[1]) > 1]
    return tuple(palm + bb)


def pair_name(a: Block, b: Block | None) -> str:
    """The MJCF name of a self-contact pair."""
    return (f"block_palm_{a[0]}_{a[1]}" if b is PALM
            else f"block_block_{a[0]}_{a[1]}_{b[0]}_{b[1]}")


def geom_names(a: Block, b: Block | None) -> tuple[str, str]:
    """The two geoms of a self-contact pair."""
    return f"block_{a[0]}_{a[1]}", ("palm" if b is PALM else f"block_{b[0]}_{b[1]}")


def pairs(cfg: Config, present=None) -> tuple[tuple[Block, Block | None], ...]:
    """The self-contact pairs of a model: none unless `physics.self_contacts`; those the joint
    ranges let meet (`reachable_pairs`), of the blocks `present` (bool [5, 3]; None = all)."""
    if not cfg.physics.self_contacts:
        return ()
    have = np.ones((N_SLOTS, MAX_DEPTH), bool) if present is None else np.asarray(present, bool)
    return tuple((a, b) for a, b in reachable_pairs(cfg.world)
                 if have[a] and (b is PALM or have[b]))


# The candidates reach.derive keeps for the default geometry (tests/test_self_contacts.py
# derives them again): all but depth-2 blocks against the palm and a finger's own blocks.
REACHABLE = tuple((a, b) for a, b in candidate_pairs()
                  if not (b is PALM and a[1] == 2) and not (b is not PALM and a[0] == b[0]))


def reachable_pairs(world: WorldConfig) -> tuple[tuple[Block, Block | None], ...]:
    """The candidate pairs the joint ranges let meet: the stored table `REACHABLE` where the
    hand's geometry is the default's (the table was derived for it by `reach.derive`, and
    tests/test_self_contacts.py derives it again), else every candidate (exact, and dearer)."""
    default = WorldConfig()
    if all(getattr(world, f) == getattr(default, f) for f in GEOMETRY_FIELDS):
        return REACHABLE
    return candidate_pairs()


GEOMETRY_FIELDS = ("palm_radius", "palm_thickness", "block_width", "length_min", "length_max",
                   "height_min", "height_max", "palm_joint_range", "block_joint_range")

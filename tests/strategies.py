"""Hypothesis strategies shared by the genome and operator tests."""

import numpy as np
from hypothesis import strategies as st

from mjx_gripper import genome as gn
from mjx_gripper.config import Config
from mjx_gripper.types import MAX_DEPTH, N_SLOTS

CFG = Config()


def f32(x: float) -> float:
    return float(np.float32(x))


@st.composite
def valid_genomes(draw, cfg: Config = CFG) -> gn.Genome:
    """Any valid genome: per-slot depths 0..3, float32 sizes within the bounds."""
    w = cfg.world
    lengths = st.floats(f32(w.length_min), f32(w.length_max), width=32)
    heights = st.floats(f32(w.height_min), f32(w.height_max), width=32)
    depths = draw(st.lists(st.integers(0, MAX_DEPTH), min_size=N_SLOTS, max_size=N_SLOTS))
    return gn.from_fingers([[(draw(lengths), draw(heights)) for _ in range(d)] for d in depths])

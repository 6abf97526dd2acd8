"""MJX's JAX backend (3.17) against MuJoCo C on one capsule-box pose from a real grasp.

The pose is the large capsule tilted 45 deg against `medium_sphere`'s block_4_1 in MuJoCo C's
run of that grasp (benchmarks/capsule_contacts.py, NOTES section 15): C finds them touching,
MJX's `capsule_convex` puts them 13.5 mm apart. (Correcting it alone does not make the JAX
backend hold that grasp: tests/test_physics_mjx.py, NOTES section 15.) Strict xfail: it fails
loudly once MJX agrees with C.
"""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

XML = """<mujoco><worldbody>
<geom name="capsule" type="capsule" size="0.033 0.028"
      pos="0.000690067884 -0.0148711514 0.0462006061"
      quat="0.858203959 0.513221712 -0.00874845125 -0.00359223323"/>
<body pos="0.0247746247 -0.0762484546 0.095512935"
      quat="0.807442684 -0.0366512379 -0.0504461012 -0.586641449">
  <joint type="slide" axis="0 0 1"/>
  <geom name="box" type="box" size="0.0140624996 0.0075 0.0412500016"/>
</body>
</worldbody><contact><pair geom1="capsule" geom2="box" margin="1"/></contact></mujoco>"""


@pytest.fixture(scope="module")
def distances():
    m = mujoco.MjModel.from_xml_string(XML)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    mx = mjx.put_model(m)
    dx = mjx.forward(mx, mjx.make_data(mx).replace(qpos=jnp.zeros(m.nq)))
    return d.contact.dist[:d.ncon].min(), float(np.asarray(dx._impl.contact.dist).min())


def test_mujoco_c_finds_them_touching(distances):
    c, _ = distances
    assert -1e-3 < c < 0.0


@pytest.mark.xfail(strict=True, reason="known MJX 3.17 capsule_convex error (NOTES section 15)")
def test_mjx_agrees_with_mujoco_c(distances):
    c, x = distances
    assert abs(x - c) < 1e-3, f"MJX {x * 1e3:.2f} mm, MuJoCo C {c * 1e3:.2f} mm"

"""Capsule-box contacts of MJX's JAX backend against MuJoCo C: `mjx_fixes.capsule_box_c` (the
package's, after C's routine) and MJX 3.17's own `capsule_convex`.

The fixed pose is the large capsule tilted 45 deg against `medium_sphere`'s block_4_1 in MuJoCo
C's run of that grasp (benchmarks/capsule_contacts.py, NOTES section 15): C finds them touching,
MJX's `capsule_convex` puts them 13.5 mm apart, the package's routine gives C's contacts. The
random poses repeat the check over a 5 cm margin (NOTES 15: C's contacts to 1e-5 mm).
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_gripper import mjx_fixes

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


def _mjx_contacts(m, collide):
    """(dist [2], pos [2, 3]) of `mjx.forward` on model m with `collide` as MJX's (capsule,
    box) collider, restoring the table after."""
    from mujoco.mjx._src import collision_driver
    from mujoco.mjx._src.types import GeomType

    key = (GeomType.CAPSULE, GeomType.BOX)
    table = collision_driver._COLLISION_FUNC
    installed = table[key]
    mx = mjx.put_model(m)
    try:
        table[key] = collide
        # a new function each time: jit(mjx.forward) would reuse the first call's trace
        dx = jax.jit(lambda m_, d_: mjx.forward(m_, d_))(
            mx, mjx.make_data(mx).replace(qpos=jnp.zeros(m.nq)))
    finally:
        table[key] = installed
    return np.asarray(dx._impl.contact.dist), np.asarray(dx._impl.contact.pos)


# JAX compiles of the collision routines: the slower tier (pytest --all; .ci/run runs it)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def contacts():
    """{engine: (dist, pos)} at the fixed pose: `c` (MuJoCo C), `fixed` (the package's
    routine in MJX), `mjx` (MJX 3.17's own)."""
    from mujoco.mjx._src import collision_driver
    from mujoco.mjx._src.types import GeomType

    m = mujoco.MjModel.from_xml_string(XML)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    own = (mjx_fixes.MJX_CAPSULE_BOX
           or collision_driver._COLLISION_FUNC[(GeomType.CAPSULE, GeomType.BOX)])
    return {"c": (d.contact.dist[:d.ncon].copy(), d.contact.pos[:d.ncon].copy()),
            "fixed": _mjx_contacts(m, mjx_fixes.capsule_box_collider()),
            "mjx": _mjx_contacts(m, own)}


def test_mujoco_c_finds_them_touching(contacts):
    dist, _ = contacts["c"]
    assert len(dist) == 2
    assert -1e-3 < dist.min() < 0.0


def test_package_capsule_box_agrees_with_mujoco_c(contacts):
    (c_dist, c_pos), (x_dist, x_pos) = contacts["c"], contacts["fixed"]
    np.testing.assert_allclose(x_dist, c_dist, atol=1e-6)  # m: 1e-3 mm
    np.testing.assert_allclose(x_pos, c_pos, atol=1e-6)


def test_mjx_own_capsule_box_is_still_wrong(contacts):
    """MJX 3.17's `capsule_convex`: 13.5 mm for C's -0.07. Remove `mjx_fixes`' capsule-box
    correction once this fails (MJX fixed upstream)."""
    c, x = contacts["c"][0].min(), contacts["mjx"][0].min()
    assert abs(x - c) > 1e-2, f"MJX {x * 1e3:.2f} mm, MuJoCo C {c * 1e3:.2f} mm"


def test_capsule_box_c_matches_mujoco_c_on_random_poses():
    """200 random poses of our large capsule around a finger block, contacts within a 5 cm
    margin: the same contacts as C, distance and position within 1e-4 mm, wherever the capsule
    penetrates the block by less than its radius. The port follows MuJoCo 3.17's routine, which
    it matched on all 200; MuJoCo 4.1's C adds or moves a second contact where the capsule's
    axis segment is inside the block (4 of these poses, 34-39 mm deep; benchmarks/NOTES.md
    section 27): there only the first contact's penetration is checked."""
    rng = np.random.default_rng(1)
    fn = jax.jit(mjx_fixes.capsule_box_c)
    worst = np.zeros(2)  # distance, position; m
    n_contacts = {1: 0, 2: 0}
    deep = 0
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        p = rng.normal(size=3)
        p *= 0.055 / np.linalg.norm(p)
        m = mujoco.MjModel.from_xml_string(f"""<mujoco><worldbody>
<geom name="c" type="capsule" size="0.033 0.028" pos="{' '.join(f'{v:.6f}' for v in p)}"
      quat="{' '.join(f'{v:.6f}' for v in q)}"/>
<body><joint type="slide"/><geom name="b" type="box" size="0.014 0.0075 0.041"/></body>
</worldbody><contact><pair geom1="c" geom2="b" margin="0.05"/></contact></mujoco>""")
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        if d.ncon == 0:
            continue
        n_contacts[d.ncon] += 1
        dist, pos, _ = fn(*(jnp.asarray(x, jnp.float32) for x in (
            d.geom_xpos[0], d.geom_xmat[0].reshape(3, 3), m.geom_size[0], d.geom_xpos[1],
            d.geom_xmat[1].reshape(3, 3), m.geom_size[1])))
        dist, pos = np.asarray(dist), np.asarray(pos)
        radius = m.geom_size[0][0]
        if min(d.contact[k].dist for k in range(d.ncon)) < -radius:  # the segment inside
            deep += 1
            assert dist[0] < -radius < 0
            continue
        if d.ncon == 1:  # C dropped the second: beyond the margin in the port too
            assert dist[1] > 0.05
        for k in range(d.ncon):
            worst[0] = max(worst[0], abs(dist[k] - d.contact[k].dist))
            worst[1] = max(worst[1], np.linalg.norm(pos[k] - d.contact[k].pos))
    assert n_contacts[1] + n_contacts[2] > 100 and n_contacts[2] > 20, n_contacts
    assert deep <= 4, deep  # the rest are compared
    assert worst.max() < 1e-7, f"largest differences (mm): {1e3 * worst}"

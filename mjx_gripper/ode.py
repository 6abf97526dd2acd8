"""The thesis's ODE world in MuJoCo's terms (configs/thesis.toml; docs/physics.md derives each
number).

The thesis ran ODE with, on every contact (Table 3.4), `mu = dInfinity` plus force-dependent slip
150 in both friction directions and soft CFM 1e-5, ERP 0.8 (Table 3.3), and world damping on
every body: each step its linear velocity is scaled by (1 - 0.01832) and its angular velocity by
(1 - 0.00673). Two mechanisms carry that into MuJoCo:

**Unbounded friction with creep** (`physics.contact_model = "ode_slip"`). ODE solves each
friction row as `v_t = slip x f_t`: no Coulomb bound, and a contact slides at a speed
proportional to the tangential force it carries. ODE puts the slip into the row's constraint
force mixing, `(A + slip / h) f = -(J v / h + a0)`. MuJoCo's soft constraint solves the same row
as `(A + R) f = aref - a0` with `aref = -b J v`, so the two are the same equation when a friction
row has damping `b = 1/h` and regulariser `R = slip / h`, and the normal row (ODE's soft CFM)
`R = soft_cfm / h`. MuJoCo sets `R = A_hat (1 - d) / d` from the impedance d (solimp) and the
pair's approximate inverse mass `A_hat` (from `body_invweight0`), and for an elliptic cone divides
a friction row's `A_hat` by `impratio`. So, per contact pair:

    d = A_hat / (A_hat + cfm / h)       (solimp dmin = dmax = d: the normal row's R = cfm / h)
    impratio = cfm / slip               (a friction row's R = R_normal / impratio = slip / h)
    solreffriction = (0, -d / h)        (direct damping b = -solref[1] / dmax = 1 / h)

In steady sliding (zero acceleration) MuJoCo's row then gives `v_t = R f / b = slip x f`: the
creep of ODE's FDS, for any pair. The cone's bound (`physics.friction`, "dInfinity") is set so
large that it never binds. MuJoCo caps d at mjMAXIMP (0.9999); where `cfm / h` asks for a harder
pair than that, every pair gets the softest normal the cap allows, so that the friction rows
(through the one global impratio) keep the exact slip.

**World damping** (`physics.linear_damping`, `physics.angular_damping`, in 1/s). ODE scales a
body's velocity by (1 - s) after each step. Under MuJoCo's implicitfast integrator a joint's
damping c is implicit, v' = v / (1 + h c), which is the same factor per step when
c = s / ((1 - s) h) (`damping_rate`). MuJoCo has no body damping, so it is put on the joints:
the object's free joint gets m x c_lin on its translations and I_i x c_ang on its rotations (its
principal inertia, scaled with the object); each hinge gets its block's own share about the hinge,
m (l^2 + h^2) (c_ang / 12 + c_lin / 4) (its own angular damping and its centre of mass's linear
damping; the share of the blocks below it is left out: ~1e-3 of the servo's damping); the slide
gets c_lin x (palm + active blocks' mass).
"""

from __future__ import annotations

import mujoco
import numpy as np

from .arrays import set_rows
from .config import Config


def damping_rate(scale_per_step: float, step: float) -> float:
    """The damping rate (1/s) that implicit damping needs to scale a velocity by
    (1 - scale_per_step) each `step` seconds, as ODE's world damping does."""
    return scale_per_step / ((1.0 - scale_per_step) * step)


def per_step_scale(rate: float, step: float) -> float:
    """The inverse of `damping_rate`: the velocity lost per step of `step` s at `rate` 1/s."""
    return rate * step / (1.0 + rate * step)


def slip_pair_params(inv_weight: np.ndarray, cfg: Config, of_object=None
                     ) -> tuple[np.ndarray, float, np.ndarray]:
    """MuJoCo parameters for pairs of approximate inverse mass `inv_weight` (1/kg, the sum of
    the two bodies' translational `body_invweight0`) that make their contacts ODE's: normal
    rows softened by soft CFM, friction rows creeping at `slip` m/(s N) (module docstring).

    `of_object` (bool [n]; None = all) marks the pairs that touch the object: their softest
    regulariser decides the one CFM (the impratio is global). Where it is above
    `physics.soft_cfm` (MuJoCo's cap on d binds: a long timestep), `effective_cfm` says so. A
    pair of the hand with itself (self_contacts.py) that would pass the cap takes d at the cap:
    a little softer than ODE's.

    Returns (d [n], impratio, solreffriction [n, 2]): solimp is (d, d, width, mid, power).
    """
    p, h = cfg.physics, cfg.world.timestep
    a = np.asarray(inv_weight, np.float64)
    mask = np.ones(a.shape, bool) if of_object is None else np.asarray(of_object, bool)
    cfm = effective_cfm(a[mask], cfg)
    d = np.minimum(a / (a + cfm / h), mujoco.mjMAXIMP)
    solreffriction = np.stack([np.zeros_like(d), -d / h], -1)
    return d, cfm / p.slip, solreffriction


def effective_cfm(inv_weight: np.ndarray, cfg: Config) -> float:
    """The soft CFM MuJoCo can give pairs of these inverse masses at this timestep: the
    thesis's `physics.soft_cfm`, or more where MuJoCo's cap on d (mjMAXIMP = 0.9999) binds,
    which needs cfm >= A_hat h (1 - cap) / cap."""
    cap, h = mujoco.mjMAXIMP, cfg.world.timestep
    need = float(np.max(inv_weight, initial=0.0)) * h * (1.0 - cap) / cap * (1 + 1e-9)
    return max(cfg.physics.soft_cfm, need)


def pair_inv_weight(m: mujoco.MjModel, pair: int) -> float:
    """MuJoCo's approximate inverse mass of a contact pair (its elliptic normal row's A_hat)."""
    b1 = m.geom_bodyid[m.pair_geom1[pair]]
    b2 = m.geom_bodyid[m.pair_geom2[pair]]
    return float(m.body_invweight0[b1, 0] + m.body_invweight0[b2, 0])


def dof_damping(xp, base, cfg: Config, *, object_dof: int, object_inertia, slide_dof: int,
                block_dof, active, length, height):
    """`base` dof_damping with the world damping added (module docstring).

    Args:
      xp: numpy or jax.numpy.
      base: float[nv], the model's damping (`physics.joint_damping` on the hinges).
      object_dof: the first of the object's six free-joint dofs.
      object_inertia: float[3], the object's principal inertia (already scaled), kg m^2.
      block_dof: int[K] hinge dofs of the blocks with `active`, `length`, `height` [K] (m).
    """
    p, w = cfg.physics, cfg.world
    c_lin, c_ang = p.linear_damping, p.angular_damping
    if c_lin == 0 and c_ang == 0:
        return base
    out = base
    trans = xp.full((3,), w.object_mass * c_lin, dtype=base.dtype)
    rot = (xp.asarray(object_inertia) * c_ang).astype(base.dtype)
    out = set_rows(xp, out, np.arange(object_dof, object_dof + 6), xp.concatenate([trans, rot]))
    mass = w.block_mass * xp.asarray(active, base.dtype)
    share = mass * (length * length + height * height) * (c_ang / 12 + c_lin / 4)
    out = set_rows(xp, out, np.asarray(block_dof), xp.asarray(base)[np.asarray(block_dof)] + share)
    slide = c_lin * (w.palm_mass + xp.sum(mass))
    return set_rows(xp, out, np.array([slide_dof]), xp.reshape(slide, (1,)).astype(base.dtype))


"""The guide contacts' friction in the compiled model: where it lives, how it is built, and
the per-step Stribeck mode.

* :class:`FrictionSlots`: one contact's friction, a rigid joint ``frictionloss`` or a set of
  Maxwell-slip elements (elasto-plastic fixed tendons), written at the clamp's phase
  boundaries;
* :func:`add_presliding`, :func:`element_stiffness`: the elements of a contact with
  pre-sliding (``guide.presliding_um``);
* :func:`exact_friction_rows`: the rigid rows' time constant corrected for the implicit
  damping, so that a sticking row stops its dof in one step;
* :class:`StribeckFriction`: ``sim.friction=stribeck``, every slot's level from its slip
  velocity before each physics step.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

PRESLIDING_ELEMENTS = 2
"""Maxwell-slip elements per contact under the shipped law ``maxwell2``: element i of N carries
F/N and slips at i/N of the pre-sliding distance, so the contact's force-displacement curve
stiffens back on reversal (memory) and reaches the breakaway force F at the pre-sliding
distance."""

PRESLIDING_LAWS = ("maxwell2", "maxwell8")
"""``guide.presliding_law``: the form of the contacts' pre-sliding curve, both generalised
Maxwell-slip (GMS) models with Masing memory, the same pre-sliding distance delta and breakaway
force F:

* ``maxwell2`` (shipped): two elements, F/2 each, slipping at delta/2 and delta: a virgin curve
  of two straight pieces, initial stiffness 1.5 F/delta;
* ``maxwell8``: eight elements fitted to the smooth virgin curve
  f(x) = F (1 - (1 - x/delta)^1.5) (initial stiffness 1.5 F/delta, tangent at breakaway), the
  piecewise-linear interpolant at x = j delta/8.

A GMS model fits a measured virgin curve with N elements (Al-Bender, Lampaert and Swevers,
IEEE Trans. Autom. Control 50 (2005) 1883); the two laws bracket how the curve's form, not
its end points, decides the small steps (docs/machine.md, "The drive's curve")."""

_SMOOTH_POWER = 1.5
_SMOOTH_ELEMENTS = 8


def presliding_elements(law: str, force_n: float, presliding_m: float):
    """The contact's Maxwell-slip elements under ``law``: (force share, stiffness [N/m]) of each,
    element i slipping at ``share_i F / k_i``."""
    if law not in PRESLIDING_LAWS:
        raise ValueError(f"guide.presliding_law must be one of {', '.join(PRESLIDING_LAWS)}, "
                         f"got {law!r}")
    if law == "maxwell2":
        n = PRESLIDING_ELEMENTS
        return [(1.0 / n, (force_n / n) / (presliding_m * i / n)) for i in range(1, n + 1)]
    n = _SMOOTH_ELEMENTS
    x = presliding_m * np.arange(n + 1) / n
    f = force_n * (1.0 - (1.0 - x / presliding_m) ** _SMOOTH_POWER)
    slope = np.diff(f) / np.diff(x)  # of each piece
    k = slope - np.append(slope[1:], 0.0)  # element j slips at x[j]: the slope drops by k_j
    return [(float(kj * xj / force_n), float(kj)) for kj, xj in zip(k, x[1:], strict=True)]


def virgin_displacement_m(elements, force_n: float, load_n: float) -> float:
    """Displacement of a contact at rest to carry ``load_n`` on its virgin curve [m]: the
    elements (``presliding_elements``) of a contact of breakaway force ``force_n``. A load at or
    above breakaway returns the pre-sliding distance (the contact slides on)."""
    load = min(abs(load_n), force_n)
    slips = sorted((share * force_n / k, share, k) for share, k in elements)
    carried, x = 0.0, 0.0
    stiff = sum(k for _, _, k in slips)
    for x_slip, _share, k in slips:  # the curve's pieces, one element slipping at each corner
        at_corner = carried + stiff * (x_slip - x)
        if load <= at_corner:
            return x + (load - carried) / stiff
        carried, x, stiff = at_corner, x_slip, stiff - k
    return x


@dataclass(frozen=True)
class FrictionSlots:
    """Where one guide contact's friction lives in the compiled model.

    A rigid contact is its slide joint's ``frictionloss``; a contact with pre-sliding is a set
    of Maxwell-slip elements, each an elasto-plastic fixed tendon on the slide joint (MuJoCo's
    ``springyield``: a spring of stiffness ``stiffness[i]`` whose anchor slips once it carries
    ``stiffness[i] x springyield``), element i carrying ``shares[i]`` of the contact's force.
    """

    dofs: tuple[int, ...] = ()
    tendons: tuple[int, ...] = ()
    shares: tuple[float, ...] = (1.0,)
    stiffness: tuple[float, ...] = ()

    def write(self, model: mujoco.MjModel, force_n: float) -> None:
        """Set the contact's total friction force [N] (the clamp PZT's engage/release)."""
        if self.dofs:
            loss = model.dof_frictionloss  # one view of the field, not one a slot
            for i, s in zip(self.dofs, self.shares, strict=False):
                loss[i] = s * force_n
        if self.tendons:
            yields = model.tendon_springyield
            for i, s, k in zip(self.tendons, self.shares, self.stiffness, strict=False):
                yields[i] = s * force_n / k

    def read(self, model: mujoco.MjModel) -> float:
        """The contact's total friction force as MuJoCo will integrate it [N]."""
        return float(sum(model.dof_frictionloss[i] for i in self.dofs)
                     + sum(model.tendon_springyield[i] * model.tendon_stiffness[i]
                           for i in self.tendons))


def exact_friction_rows(model: mujoco.MjModel, dofs) -> np.ndarray:
    """Set the friction time constant of the joint friction rows of ``dofs`` so that a
    sticking row stops its dof in one step.

    MuJoCo solves the friction rows against the bare mass matrix M, then the implicit
    integrators (and Euler, for joint damping) integrate the velocity with M + dt D, D the
    damping they treat implicitly (here the feed PZT's, which MuJoCo keeps on the diagonal of
    each slide and clamping stage: it drops entries between kinematic trees). A friction row
    of dof i (Jacobian J = e_i) that asks for the
    acceleration -v/dt then delivers only r = J (M + dt D)^-1 J' / J M^-1 J' of it: each step
    the engaged clamp left 29 % of the clamping stage's velocity (dt = 10 us) and the step
    came out 0.4-0.6 % long. A friction row's reference acceleration is -b v with
    b = 2/(d_max tc); tc = 2 dt r asks for 1/r times more, which the implicit update brings
    back to -v/dt. MuJoCo's floor tc >= 2 dt (refsafe) must be off for this; the model
    disables it. The damping is read from what MuJoCo integrates (``qDeriv`` after a step):
    MuJoCo 4.2 integrates cross-branch tendon and actuator damping (the feed PZT's, between
    slide and clamping stage) explicitly, so there r = 1 and tc = 2 dt; earlier releases kept
    part of it implicit. Returns the time constants set [s].
    """
    dofs = list(dofs)
    dt = float(model.opt.timestep)
    if not dofs:
        return np.zeros(0)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    damping = np.zeros((model.nv, model.nv))
    integrator = mujoco.mjtIntegrator(model.opt.integrator)
    if integrator in (mujoco.mjtIntegrator.mjINT_IMPLICIT, mujoco.mjtIntegrator.mjINT_IMPLICITFAST):
        mujoco.mj_step(model, data)  # fills qDeriv, MuJoCo's d qfrc_smooth / d qvel
        for row in range(model.nv):  # sparse layout: D_rowadr, D_rownnz, D_colind
            adr, nnz = model.D_rowadr[row], model.D_rownnz[row]
            damping[row, model.D_colind[adr:adr + nnz]] = -data.qDeriv[adr:adr + nnz]
    elif integrator == mujoco.mjtIntegrator.mjINT_EULER and not (
            model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP):
        damping = np.diag(model.dof_damping)
    inv_bare = np.linalg.inv(mass)
    inv_implicit = np.linalg.inv(mass + dt * damping)
    refsafe = not (model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    out = []
    for i in dofs:
        ratio = inv_implicit[i, i] / inv_bare[i, i]
        tc = 2 * dt if refsafe else 2 * dt * ratio  # MuJoCo would clamp a shorter tc to 2 dt
        model.dof_solref[i, 0] = tc
        out.append(tc)
    return np.array(out)


def element_stiffness(force_n: float, presliding_m: float, law: str = "maxwell2") -> list[float]:
    """The Maxwell-slip elements' stiffnesses under ``law`` [N/m] (``maxwell2``: element i of N
    carries F/N, slips at i delta / N, so k_i = F / (i delta))."""
    return [k for _, k in presliding_elements(law, force_n, presliding_m)]


def add_presliding(spec, joint, presliding_m: float, law: str = "maxwell2") -> None:
    """Replace the rigid friction of the slide ``joint`` (an MjSpec joint) by Maxwell-slip
    elements of ``law`` (:data:`PRESLIDING_LAWS`).

    Each element is a fixed tendon on the slide joint with MuJoCo's elasto-plastic spring
    (``stiffness`` k_i, ``springyield`` f_i / k_i): a massless spring in series with a Coulomb
    slider of level f_i, its slip held in ``mjData.plastic``. No body, no degree of freedom,
    no constraint row: the contact adds nothing to nv and nothing to the solver. The clamp's
    engage/release writes each element's yield (:class:`FrictionSlots`), its stiffness stays
    that of the engaged contact. The elements have no damping of their own (model/README.md,
    "Friction at the nanometre scale").
    """
    name = joint.name
    force = float(joint.frictionloss)
    for i, (share, k_i) in enumerate(presliding_elements(law, force, presliding_m), start=1):
        ten = spec.add_tendon(name=f"{name}_contact{i}")
        ten.stiffness = [k_i, 0.0, 0.0]
        ten.springyield = share * force / k_i
        ten.wrap_joint(name, 1.0)
    joint.frictionloss = 0.0


_SLIP_M = 1e-16
"""An element's anchor that moved more than this in one step slipped [m] (positions are of
order 1e-5 m: rounding moves them by about 1e-21 m)."""


class StribeckFriction:
    """The high-fidelity friction mode: each guide contact's friction from its slip velocity.

    Before every physics step, F(v) = F_k (1 + (r - 1) exp(-(v / v_s)^2)) on every friction
    slot, v the slot's own slip velocity: a rigid contact's joint velocity; for a pre-sliding
    element, its slide's velocity while the element slips (its anchor in ``mjData.plastic``
    moved in the last step) and 0 while it holds elastically, whatever its slide does (the
    generalized Maxwell-slip rule: an element that slips goes on slipping on the curve until
    its slide turns back, then sticks at the static level). A contact at rest holds up to
    r F_k, one that has broken away slides at F_k once v >> v_s. F_k is the kinetic level
    the cycle sets (the clamp's engage/release).
    """

    def __init__(self, machine) -> None:
        m, design = machine.model, machine.design
        self.ratio = design.guide_static_ratio
        self.v_s = design.guide_stribeck_velocity_m_s
        dofs, ten, ten_k, kinetic_dof, kinetic_ten = [], [], [], [], []
        self._clamp_dof, self._clamp_ten, self._share_dof, self._share_ten = {}, {}, {}, {}
        for a in machine.axis:
            for role, slots in (("main", machine.axis[a].main_friction),
                                ("clamp", machine.axis[a].clamp_friction)):
                total = slots.read(m)  # a slot is a joint's friction or elements, not both
                shares_dof = slots.shares if slots.dofs else ()
                shares_ten = slots.shares if slots.tendons else ()
                n_dof, n_ten = len(shares_dof), len(shares_ten)
                if role == "clamp":
                    self._clamp_dof[a] = np.arange(len(dofs), len(dofs) + n_dof)
                    self._clamp_ten[a] = np.arange(len(ten), len(ten) + n_ten)
                    self._share_dof[a] = np.array(shares_dof)
                    self._share_ten[a] = np.array(shares_ten)
                dofs += list(slots.dofs)
                kinetic_dof += [s * total for s in shares_dof]
                ten += list(slots.tendons)
                ten_k += list(slots.stiffness)
                kinetic_ten += [s * total for s in shares_ten]
        self._dof_idx = np.array(dofs, dtype=int)
        self._ten_idx = np.array(ten, dtype=int)
        self._ten_k = np.array(ten_k, dtype=float)
        self._plastic = np.array([m.tendon_plasticadr[i] for i in ten], dtype=int)
        self._kinetic_dof = np.array(kinetic_dof, dtype=float)
        self._kinetic_ten = np.array(kinetic_ten, dtype=float)
        self._saved_dof = self._kinetic_dof.copy()
        self._saved_ten = self._kinetic_ten.copy()
        self._anchor: np.ndarray | None = None

    def set_kinetic(self, axis: str, force_n: float) -> None:
        """The clamp of ``axis`` engaged or released: its kinetic level [N]."""
        self._kinetic_dof[self._clamp_dof[axis]] = self._share_dof[axis] * force_n
        self._kinetic_ten[self._clamp_ten[axis]] = self._share_ten[axis] * force_n

    def _law(self, kinetic: np.ndarray, v: np.ndarray) -> np.ndarray:
        return kinetic * (1.0 + (self.ratio - 1.0) * np.exp(-(v / self.v_s) ** 2))

    def update(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if self._dof_idx.size:
            m.dof_frictionloss[self._dof_idx] = self._law(self._kinetic_dof,
                                                          d.qvel[self._dof_idx])
        if self._ten_idx.size:
            anchor = d.plastic[self._plastic]
            slipping = (np.zeros(anchor.shape, dtype=bool) if self._anchor is None
                        else np.abs(anchor - self._anchor) > _SLIP_M)
            self._anchor = anchor.copy()
            v = np.where(slipping, d.ten_velocity[self._ten_idx], 0.0)
            m.tendon_springyield[self._ten_idx] = self._law(self._kinetic_ten, v) / self._ten_k

    def restore(self, m: mujoco.MjModel) -> None:
        """The model's kinetic levels back (the run is over)."""
        m.dof_frictionloss[self._dof_idx] = self._saved_dof
        m.tendon_springyield[self._ten_idx] = self._saved_ten / self._ten_k
        self._anchor = None

"""The compiled forces a vehicle module supplies: the slot the law's templates are built around.

The compiled templates (``mjtrack.vehicles.equations``, ``mjtrack.control.kernel``,
``mjtrack.hotloop``) import these names with the mark ``# mjtrack: specialise``;
``mjtrack.specialise`` rewrites that import to the vehicle's own module, so the law is compiled
for one vehicle with its forces inlined. A vehicle module defines all four with these signatures,
numba-compiled (``mjtrack._jit.njit``), reading the flat parameter vector ``prm`` and accepting
complex v and w (alpha-dot is a complex step), and ``DIMS``. The stand-ins here only say what is missing.
"""


def _unbound(name):
    def stand_in(*args):
        raise RuntimeError(f"{name} of mjtrack.vehicles.slot is a stand-in: use the template specialised to a "
                           "vehicle (mjtrack.specialise.for_vehicle)")
    stand_in.__name__ = name
    return stand_in


#: forces_v(prm, v, R) -> (f_v1, f_v2): the force terms independent of w, and the (n, n_w) matrix
#: of those linear in w (Assumption 1), body frame.
forces_v = _unbound("forces_v")
#: forces_w(prm, v, w, R) -> f_w: the remaining torques of (2b), body frame.
forces_w = _unbound("forces_w")
#: damping(prm, v) -> D(v), n x n, with f_v1 = -D(v) v + the rest (Section 5's form of h).
damping = _unbound("damping")
#: angular_damping(prm, v, w) -> D_w, n_w x n_w, with f_w = -D_w w + the rest (Section 5's u2).
angular_damping = _unbound("angular_damping")

#: DIMS = (n, n_w, n_a): the dimensions of p and of w, and the number of actuated angular axes. The law
#: is compiled with them as constants, so that its loops over them unroll (``mjtrack.specialise``
#: checks them against each model of the module). The stand-in fails to compile.
DIMS = None

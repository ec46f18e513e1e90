"""The compiled forces a vehicle module supplies: the slot the law's templates are built around.

The compiled templates (``mjtrack.vehicles.equations``, ``mjtrack.control.kernel``,
``mjtrack.sim.hotloop``) import these names with the mark ``# mjtrack: specialise``;
``mjtrack.support.specialise`` rewrites that import to the vehicle's own module, so the law is compiled
for one vehicle with its forces inlined. A vehicle module defines all four with these signatures,
numba-compiled (``mjtrack.support._jit.njit``), reading the flat parameter vector ``prm`` and accepting
complex v and w (alpha-dot is a complex step), and ``DIMS``. Each writes into the arrays it is given,
of the evaluation's dtype (the law's are views of its stack frame, so a call allocates nothing), and
writes every entry of them; ``mjtrack.vehicles.equations`` has the forms that return new arrays, for
Python callers. The stand-ins here only say what is missing.
"""


def _unbound(name):
    def stand_in(*args):
        raise RuntimeError(f"{name} of mjtrack.vehicles.slot is a stand-in: use the template specialised to a "
                           "vehicle (mjtrack.support.specialise.for_vehicle)")
    stand_in.__name__ = name
    return stand_in


#: forces_v_to(fv1, fv2, prm, v, R): the force terms independent of w into fv1 (n,), and the (n, n_w)
#: matrix of those linear in w (Assumption 1) into fv2, body frame.
forces_v_to = _unbound("forces_v_to")
#: forces_w_to(fw, prm, v, w, R): the remaining torques of (2b) into fw (n_w,), body frame.
forces_w_to = _unbound("forces_w_to")
#: damping_to(D, prm, v): D(v), n x n, with f_v1 = -D(v) v + the rest (Section 5's form of h).
damping_to = _unbound("damping_to")
#: angular_damping_to(Dw, prm, v, w): D_w, n_w x n_w, with f_w = -D_w w + the rest (Section 5's u2).
angular_damping_to = _unbound("angular_damping_to")

#: DIMS = (n, n_w, n_a): the dimensions of p and of w, and the number of actuated angular axes. The law
#: is compiled with them as constants, so that its loops over them unroll (``mjtrack.support.specialise``
#: checks them against each model of the module). The stand-in fails to compile.
DIMS = None

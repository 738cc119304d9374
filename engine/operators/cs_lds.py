"""cs_lds's measurement model (Sankaranarayanan et al.): the coefficients Theta of C's columns in
a basis Psi -> every frame's compressive measurements, y_t = C x_t, z_t = [Phi_c; Phi_i,t] y_t.
Functions of (basis, frame shape, Theta, data) with data = (Phi_c, Phi_i, states), so the
solver's compiled loop takes the matrices as arguments; LdsMeasurements binds them, for the
adjointness test and for callers that want an operator."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from engine.operators.base import LinearOperator, register_operator
from engine.operators.transforms import DCT


def lds_forward(psi, shape, theta, data):
    """(d, H, W) coefficients of C's columns -> (T, M) measurements."""
    h, w = shape
    phi_c, phi_i, states = data
    c = psi.adjoint(theta).reshape(theta.shape[0], h * w)  # rows: C^T
    frames = states.T @ c  # (T, N): y_t = C x_t
    return jnp.concatenate([frames @ phi_c.T, jnp.einsum("tmn,tn->tm", phi_i, frames)], 1)


def lds_adjoint(psi, shape, r, data):
    """(T, M) -> (d, H, W): the adjoint of lds_forward."""
    h, w = shape
    phi_c, phi_i, states = data
    mc = phi_c.shape[0]
    back = r[:, :mc] @ phi_c + jnp.einsum("tmn,tm->tn", phi_i, r[:, mc:])  # (T, N)
    return psi.forward((states @ back).reshape(states.shape[0], h, w))


class LdsMeasurements(LinearOperator):
    def __init__(self, psi, shape, data, dtype) -> None:
        self.psi, self.shape, self.data = psi, tuple(shape), data
        self.dtype = np.dtype(dtype)
        phi_c, phi_i, states = data
        self.in_shape = (states.shape[0], *self.shape)
        self.out_shape = (states.shape[1], phi_c.shape[0] + phi_i.shape[1])

    def forward(self, x):
        return lds_forward(self.psi, self.shape, x, self.data)

    def adjoint(self, y):
        return lds_adjoint(self.psi, self.shape, y, self.data)


@register_operator("cs_lds_measurements")
def _sample(rng, dtype):
    d, h, w, frames, common, innovation = 2, 4, 4, 5, 3, 2
    data = (
        jnp.asarray(rng.standard_normal((common, h * w)).astype(dtype)),
        jnp.asarray(rng.standard_normal((frames, innovation, h * w)).astype(dtype)),
        jnp.asarray(rng.standard_normal((d, frames)).astype(dtype)),
    )
    return LdsMeasurements(DCT((d, h, w), 2, dtype), (h, w), data, dtype)

"""Total variation, anisotropic or isotropic, along 1, 2 (per frame) or 3 (spatio-temporal)
trailing axes, with its prox by the fast gradient projection on the dual (Beck & Teboulle 2009),
a convergent inner solver. (The capped per-frame denoiser GAP-TV plugs in is
engine.priors.chambolle_tv.)"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from engine.operators.differences import FiniteDifference
from engine.priors.base import Prior
from engine.solvers.common import fista_momentum


class TotalVariation(Prior):
    """weight TV(x). time_ratio (3-D only): the differences in time become an L1 term of their
    own, time_ratio times as costly as the (isotropic) spatial ones: a still background with a
    moving object has sparse changes in time, which the isotropic 3-D norm blurs into space."""

    def __init__(
        self,
        weight: float,
        ndim: int = 2,
        isotropic: bool = True,
        iterations: int = 100,
        time_ratio: float | None = None,
    ) -> None:
        if ndim not in (1, 2, 3):
            raise ValueError("TV over 1, 2 or 3 trailing axes")
        if time_ratio is not None and (ndim != 3 or not isotropic):
            raise ValueError("time_ratio is for isotropic 3-D TV")
        self.weight, self.ndim, self.isotropic, self.iterations = (
            weight,
            ndim,
            isotropic,
            iterations,
        )
        self.time_ratio = time_ratio

    def _grad(self, x) -> FiniteDifference:
        return FiniteDifference(x.shape, self.ndim, x.dtype)

    def _magnitude(self, g):
        if self.time_ratio is not None:
            return self.time_ratio * jnp.abs(g[0]) + jnp.sqrt(jnp.sum(g[1:] * g[1:], axis=0))
        return jnp.sqrt(jnp.sum(g * g, axis=0)) if self.isotropic else jnp.abs(g)

    def value(self, x):
        return self.weight * jnp.sum(self._magnitude(self._grad(x).forward(x)))

    def _project(self, p):
        """Onto the dual ball: |p| <= 1 per component (anisotropic) or per pixel (isotropic);
        with time_ratio, |p_time| <= time_ratio and the spatial part isotropic."""
        if self.time_ratio is not None:
            space = p[1:] / jnp.maximum(1.0, jnp.sqrt(jnp.sum(p[1:] * p[1:], axis=0)))[None]
            time = jnp.clip(p[:1], -self.time_ratio, self.time_ratio)
            return jnp.concatenate([time, space])
        if self.isotropic:
            return p / jnp.maximum(1.0, jnp.sqrt(jnp.sum(p * p, axis=0)))[None]
        return jnp.clip(p, -1.0, 1.0)

    def prox(self, x, step):
        lam = jnp.asarray(step * self.weight, x.dtype)
        d = self._grad(x)
        lipschitz = 4.0 * self.ndim  # ||D||^2 <= 4 per differenced axis
        safe_lam = jnp.maximum(lam, jnp.finfo(x.dtype).tiny)

        def body(_, carry):
            p, r, t = carry
            p_new = self._project(
                r + d.forward(x - safe_lam * d.adjoint(r)) / (lipschitz * safe_lam)
            )
            r, t_new = fista_momentum(p_new, p, t)
            return p_new, r, t_new

        p0 = jnp.zeros(d.out_shape, x.dtype)
        p, _, _ = jax.lax.fori_loop(0, self.iterations, body, (p0, p0, jnp.asarray(1.0, x.dtype)))
        return jnp.where(lam > 0, x - lam * d.adjoint(p), x)

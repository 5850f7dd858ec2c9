"""Kelvin–Voigt St. Venant–Kirchhoff law with a stimulus eigenstrain (paper eqs. 1–9).

A pure function: strains in, stress out, no hidden state.

    ε^VE = E − ε⁴ᴰ,   S = D ε^VE + D^vis ε̇^VE,   D^vis = (c/E) D

The paper builds D^vis from (c, ν) exactly as D from (E, ν) (eqs. 2–4), so D^vis is D
scaled by τ = c/E; that is why a single Lamé pair and one time constant per element
suffice, and why plane stress reduces both parts the same way.

Time-discrete use (implicit integrator): ε̇^VE_{n+1} = α₀ ε^VE_{n+1} + Σ_k α_k ε^VE_{n+1−k}
(BDF coefficients), so ∂S/∂E = (1 + τ α₀) D — the factor the tangent kernel receives.
Applying the difference formula to Green strains keeps the viscous stress zero under rigid
rotation, exactly as the continuous rate does.

In 2D plane strain the out-of-plane elastic strain ε^VE_zz = −ε⁴ᴰ_zz (zero unless the
stimulus is asked to act on zz) enters only through the trace: ``zz``.
"""

from __future__ import annotations

import numpy as np


def lame(E: np.ndarray, nu: np.ndarray, plane_stress: bool = False):
    """Lamé constants (λ, μ) of (E, ν); under plane stress λ* = 2λμ/(λ + 2μ)."""
    E = np.asarray(E, float)
    nu = np.asarray(nu, float)
    lam = nu * E / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    if plane_stress:
        lam = 2.0 * lam * mu / (lam + 2.0 * mu)
    return lam, mu


def kelvin_voigt_stress(eve: np.ndarray, eve_rate: np.ndarray, lam: np.ndarray,
                        mu: np.ndarray, tau: np.ndarray, zz: np.ndarray | None = None,
                        zz_rate: np.ndarray | None = None) -> np.ndarray:
    """Second Piola–Kirchhoff stress S (nel, nq, d, d).

    eve, eve_rate: elastic strain ε^VE and its rate at quadrature points (nel, nq, d, d);
    lam, mu, tau: per element (nel,); zz, zz_rate: out-of-plane ε^VE_zz per element.
    """
    d = eve.shape[-1]
    eye = np.eye(d)
    tr = np.trace(eve, axis1=2, axis2=3)
    tr_rate = np.trace(eve_rate, axis1=2, axis2=3)
    if zz is not None:
        tr = tr + zz[:, None]
        tr_rate = tr_rate + zz_rate[:, None]
    lam_ = lam[:, None, None, None]
    mu_ = mu[:, None, None, None]
    tau_ = tau[:, None, None, None]
    elastic = lam_ * tr[..., None, None] * eye + 2.0 * mu_ * eve
    viscous = lam_ * tr_rate[..., None, None] * eye + 2.0 * mu_ * eve_rate
    return elastic + tau_ * viscous

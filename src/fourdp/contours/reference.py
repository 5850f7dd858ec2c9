"""The dataset's own data-driven model, the baseline a physics prediction must beat:
second-order polynomial regression of θ_tip on thickness ratio and temperature,
re-implemented here (it reproduces the published test MAE of 45.2°).
"""

from __future__ import annotations

import numpy as np

from .measured import StateData


def file_theta(sd: StateData) -> float:
    """θ_tip (degrees) as the data-driven model is trained and scored on: the file's own
    ∫κ ds where the contour file has one, else the geometric turning angle."""
    v = sd.measured.get("theta_file_deg")
    return sd.measured["theta_deg"] if v is None else v


def polynomial_reference(train: list[StateData], test: list[StateData]) -> np.ndarray:
    """The dataset's PolyLinear model, re-implemented: features (r, r/(1+r), T in °C),
    all monomials of degree ≤ 2 without the constant, standardised, ordinary least
    squares with an intercept (minimum-norm where the 10 train states leave it
    rank-deficient). Trained on the train θ_tip; returns its θ_tip for ``test``."""
    def features(rows):
        r = np.array([sd.state.ratio for sd in rows])
        T = np.array([sd.state.temperature_C for sd in rows])
        b = [r, r / (1 + r), T]
        cols = b + [b[i] * b[j] for i in range(3) for j in range(i, 3)]
        return np.column_stack(cols)
    X, Xt = features(train), features(test)
    y = np.array([file_theta(sd) for sd in train])
    mu, sd_ = X.mean(axis=0), X.std(axis=0)
    sd_[sd_ == 0] = 1.0
    Z, Zt = (X - mu) / sd_, (Xt - mu) / sd_
    zm, ym = Z.mean(axis=0), y.mean()
    coef, *_ = np.linalg.lstsq(Z - zm, y - ym, rcond=None)
    return Zt @ coef + (ym - zm @ coef)

"""The noise level and the lack-of-fit test (no simulation): calibrated on pure noise,
powerful on a smooth systematic residual, and replicates used when present."""

from __future__ import annotations

import numpy as np

from fourdp.diagnose import Recording, estimate_noise, strip_markers
from fourdp.diagnose.residuals import ALPHA


def _rec(r: np.ndarray) -> Recording:
    mk = strip_markers(30.0, 4.0, r.shape[2])
    return Recording(np.arange(r.shape[1], dtype=float), [f"m{i}" for i in range(r.shape[2])],
                     mk, r + mk[None, None], [str(i) for i in range(r.shape[0])])


def test_pure_noise_gives_sigma_and_few_false_alarms():
    """On Gaussian noise (σ = 0.03 mm, 12 markers × 9 frames) the estimate is unbiased
    within 2% over 200 seeds, and the lack-of-fit test rejects at about its level
    (α = 0.001: at most 2 of 200)."""
    ratios, alarms = [], 0
    for seed in range(200):
        r = 0.03 * np.random.default_rng(seed).standard_normal((1, 9, 12, 2))
        e = estimate_noise(_rec(r), r)
        ratios.append(e.sigma / 0.03)
        alarms += e.p < ALPHA
    assert abs(np.mean(ratios) - 1.0) < 0.02
    assert alarms <= 2


def test_a_smooth_residual_two_noise_levels_large_is_significant():
    """A residual growing linearly to the tip (a rotation at the clamp, 2σ RMS) is a
    lack of fit, and σ is still the noise's."""
    rng = np.random.default_rng(7)
    mk = strip_markers(30.0, 4.0, 12)
    ramp = (mk[:, 0] / 30.0)[None, None, :, None] * np.array([0.0, 0.1])
    r = 0.03 * rng.standard_normal((1, 9, 12, 2)) + ramp
    e = estimate_noise(_rec(r), r)
    assert e.p < 1e-10
    assert abs(e.sigma / 0.03 - 1) < 0.15


def test_repeated_trials_give_the_pure_error():
    """With trials, σ is the scatter of the trials about their mean — even when every
    trial shares the same large systematic offset."""
    rng = np.random.default_rng(4)
    r = 0.05 * rng.standard_normal((4, 3, 6, 2)) + 0.4
    e = estimate_noise(_rec(r), r)
    assert "trials" in e.method
    assert abs(e.sigma / 0.05 - 1) < 0.15
    assert e.p < 1e-10


def test_given_noise_is_used_as_is():
    r = 0.03 * np.random.default_rng(5).standard_normal((1, 1, 4, 2))
    e = estimate_noise(_rec(r), r, given=0.03)
    assert e.sigma == 0.03 and e.method == "given" and e.reliable
    assert not estimate_noise(_rec(r), r).reliable      # 4 markers, 1 frame: cannot tell


def test_a_few_lost_tracks_do_not_inflate_the_noise():
    """Three wild points (a tracker jumping 1 mm) among 216: the robust scale takes over
    and σ stays within 15% of the true 0.03 mm (least squares alone would double it)."""
    r = 0.03 * np.random.default_rng(6).standard_normal((1, 9, 12, 2))
    r[0, 2, 3, 1] += 1.0
    r[0, 5, 7, 0] -= 1.0
    r[0, 8, 11, 1] += 1.0
    e = estimate_noise(_rec(r), r)
    assert "robust" in e.method and abs(e.sigma / 0.03 - 1) < 0.15

"""Descriptors, point-to-curve distances and registration on curves with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from fourdp.contours import (contour_residuals, curvature_profile, descriptors,
                             point_to_curve, register, turning_angle)


def arc(R, degrees, n, start_deg=-90.0, centre=(0.0, 0.0)):
    """Counter-clockwise circular arc of radius R sweeping ``degrees``."""
    a = np.radians(start_deg) + np.linspace(0.0, np.radians(degrees), n)
    return np.column_stack([centre[0] + R * np.cos(a), centre[1] + R * np.sin(a)])


def spiral(n=400):
    """An asymmetric curve (curvature growing along it), so a mirror image differs."""
    s = np.linspace(0.0, 20.0, n)
    phi = 0.004 * s ** 2 + 0.05 * s
    ds = np.diff(s)
    x = np.concatenate([[0.0], np.cumsum(np.cos(phi[:-1]) * ds)])
    y = np.concatenate([[0.0], np.cumsum(np.sin(phi[:-1]) * ds)])
    return np.column_stack([x, y])


@pytest.mark.parametrize("degrees", [30.0, 180.0, 333.0, 420.0, -250.0])
def test_turning_angle_of_a_circular_arc_is_exact(degrees):
    R = 6.0
    P = arc(R, abs(degrees), 4001)
    if degrees < 0:                       # clockwise: the mirror image
        P = P * [1.0, -1.0]
    d = descriptors(P)
    L = R * np.radians(abs(degrees))
    assert d["theta_deg"] == pytest.approx(degrees, abs=1e-6)
    assert d["length"] == pytest.approx(L, rel=1e-6)
    assert d["mean_curvature"] == pytest.approx(np.sign(degrees) / R, rel=1e-6)
    assert d["curvature_std"] < 1e-6
    assert d["chord"] == pytest.approx(2 * R * abs(np.sin(np.radians(degrees) / 2)), abs=1e-6)
    # traversed backwards, the turn changes sign
    assert turning_angle(P[::-1]) == pytest.approx(-degrees, abs=1e-6)


def test_coarse_polyline_through_an_arc_gives_the_arc_not_the_chords():
    P = arc(5.0, 300.0, 31)               # 30 chords, as a simulated node row
    assert turning_angle(P, end_tangents="chord") == pytest.approx(290.0, abs=1e-9)
    assert turning_angle(P) == pytest.approx(300.0, abs=0.2)
    kappa, s = curvature_profile(P, 31)
    assert np.allclose(kappa, 0.2, rtol=1e-2)


def test_curvature_spread_of_two_arcs():
    a = arc(2.0, 90.0, 2001)                                # κ = 0.5 over π
    b = arc(4.0, 45.0, 2001, start_deg=0.0, centre=a[-1] - [4.0, 0.0])  # κ = 0.25 over π
    P = np.vstack([a, b[1:]])
    d = descriptors(P, samples=401)
    assert d["theta_deg"] == pytest.approx(135.0, abs=1e-4)
    assert d["mean_curvature"] == pytest.approx(np.radians(135) / (2 * np.pi), rel=1e-6)
    assert d["curvature_std"] == pytest.approx(0.125, rel=0.02)   # half of 0.5 − 0.25


def test_point_to_curve_distance_is_exact_for_a_known_offset():
    line = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])
    pts = np.array([[1.0, 0.7], [2.5, -0.3], [4.5, 1.0], [3.0, 2.0], [-1.0, 0.0]])
    proj = point_to_curve(pts, line)
    assert np.allclose(proj.distance, [0.7, 0.3, 0.5, 1.0, 1.0])
    assert np.allclose(proj.signed[:4], [0.7, -0.3, -0.5, 1.0])
    assert np.allclose(proj.parameter[:4], [1.0, 2.5, 5.0, 6.0])
    # a circle at radius R + d, against a dense polygon of radius R
    R, d = 5.0, 0.25
    circle = arc(R, 360.0, 20001)
    outer = arc(R + d, 360.0, 97)[:-1]
    assert np.allclose(point_to_curve(outer, circle).distance, d, atol=1e-6)


@pytest.mark.parametrize("reflected", [False, True])
def test_registration_recovers_a_known_rigid_motion(reflected):
    P = spiral()
    angle = np.radians(127.0)
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    t = np.array([13.0, -4.5])
    Q = (P * ([1.0, -1.0] if reflected else [1.0, 1.0])) @ R.T + t
    Q = Q[::-1]                               # and traversed the other way
    # measured = Q; simulated = P: the registration maps Q back onto P
    reg = register(Q, P, reflection=True)
    assert reg.reflected == reflected
    assert reg.rms < 1e-6
    assert np.allclose(reg.apply(Q), P[::-1], atol=1e-6)
    assert np.allclose(reg.inverse(P), Q[::-1], atol=1e-6)
    cmp = contour_residuals(P, Q, reflection=True)
    assert np.max(np.abs(cmp.residual)) < 1e-6
    assert cmp.measured["theta_deg"] == pytest.approx(
        (1 if reflected else -1) * cmp.simulated["theta_deg"], abs=1e-6)


def test_mirror_image_is_not_matched_without_reflection():
    P = spiral()
    Q = P * [1.0, -1.0] + [2.0, 1.0]
    assert register(Q, P, reflection=False).rms > 0.05
    assert register(Q, P, reflection=True).rms < 1e-6


def test_residuals_locate_a_local_bump():
    P = np.column_stack([np.linspace(0, 10, 501), np.zeros(501)])
    Q = P.copy()
    bump = np.exp(-((Q[:, 0] - 7.0) / 0.4) ** 2) * 0.3
    Q[:, 1] += bump
    cmp = contour_residuals(P, Q)
    k = int(np.argmax(np.abs(cmp.residual)))
    assert cmp.s_norm[k] == pytest.approx(0.7, abs=0.03)
    assert cmp.max == pytest.approx(0.3, rel=0.15)

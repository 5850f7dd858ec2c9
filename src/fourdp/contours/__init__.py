"""Traced contours (real recordings without marker identity) and their comparison with
simulated shapes: readers (Kappa exports, plain ``x,y`` CSV), shape descriptors, rigid
registration with point-to-curve residuals, and the PNIPAM/PDMS calibration study
(:mod:`fourdp.contours.study`)."""

from .geometry import (ContourComparison, Registration, compare, contour_residuals,
                       curvature_profile, descriptors, point_to_curve, register, resample,
                       turning_angle)
from .io import Contour, State, find_states, load_state, read_contour, read_kappa, read_xy
from .simulated import strip_line

__all__ = ["Contour", "ContourComparison", "Registration", "State", "compare",
           "contour_residuals", "curvature_profile", "descriptors", "find_states",
           "load_state", "point_to_curve", "read_contour", "read_kappa", "read_xy",
           "register", "resample", "strip_line", "turning_angle"]

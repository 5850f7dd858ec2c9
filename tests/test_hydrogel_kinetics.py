"""Hydrogel swelling kinetics (plugins/hydrogel.py): the single- and bi-exponential forms.

References: the closed forms u(t) = u∞ (1 − e^(−t/τ)) and u∞ [(1 − w)(1 − e^(−t/τ)) +
w (1 − e^(−t/τ₂))] (Momeni et al., the paper's ref. 19), their time derivatives by central
differences, and the limits u(0) = 0, u(∞) = u∞.
"""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from fourdp.cli import studyctl
from fourdp_plugins.hydrogel import Hydrogel


def gel(**kw):
    return Hydrogel("gel", E=0.3, nu=0.45, **kw)


def test_biexponential_closed_form_and_rate():
    """Values at chosen times, the same final strain as one mode, and the analytic rate
    equal to a central difference (to 1e-8 relative)."""
    g = gel(u_inf=0.3, tau=1.5, tau2=12.0, weight2=0.35)
    for t in (0.0, 0.7, 1.5, 12.0, 40.0):
        expected = 0.3 * (0.65 * (1 - np.exp(-t / 1.5)) + 0.35 * (1 - np.exp(-t / 12.0)))
        assert g.stimulus_strain(t) == pytest.approx(np.full(3, expected), abs=1e-15)
        if t > 0:
            h = 1e-5
            fd = (g.stimulus_strain(t + h) - g.stimulus_strain(t - h)) / (2 * h)
            assert g.stimulus_strain_rate(t) == pytest.approx(fd, rel=1e-8)
    assert g.stimulus_strain(1e4) == pytest.approx(np.full(3, 0.3))
    single = gel(u_inf=0.3, tau=1.5)
    assert single.stimulus_strain(3.0) == pytest.approx(np.full(3, 0.3 * (1 - np.exp(-2.0))))


MODEL = """
include = ["{base}"]
[materials.gel]
{fields}
"""


@pytest.mark.parametrize("fields,field,message", [
    ("tau2 = 10.0\nweight2 = 1.5", "weight2", "between 0 and 1"),
    ("weight2 = 0.3", "weight2", "needs tau2"),
    ("tau2 = -1.0\nweight2 = 0.3", "tau2", "must be > 0"),
])
def test_bad_kinetics_is_one_line_exit_2(tmp_path, fields, field, message):
    from pathlib import Path
    base = (Path(__file__).resolve().parents[1] / "studies" / "fig2b_forward.toml").as_posix()
    model = tmp_path / "m.toml"
    model.write_text(MODEL.format(base=base, fields=fields))
    res = CliRunner().invoke(studyctl, ["simulate", str(model), "-o", str(tmp_path / "r.h5")])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and f"materials.gel.{field}" in err and message in err

"""The temperature-driven hydrogel: strain law limits, table interpolation, programme,
model-file fields and errors."""

from __future__ import annotations

import numpy as np
import pytest

from fourdp.config import Table
from fourdp.errors import UserError
from fourdp.plugins import plugin_manager
from fourdp_plugins.thermo_hydrogel import (TemperatureProgramme, ThermoHydrogel,
                                            logistic_slope, logistic_strain)

LOGISTIC = dict(law="logistic", u_low=0.3, u_high=-0.1, T_c=305.15, width=2.0)


def gel(programme=None, **kw):
    programme = programme or TemperatureProgramme.ramp(318.15, 293.15, 1.0)
    return ThermoHydrogel("gel", programme=programme, E=0.1, nu=0.4, **kw)


def test_logistic_law_limits_midpoint_and_slope():
    f = lambda T: logistic_strain(T, 0.3, -0.1, 305.15, 2.0)   # noqa: E731
    assert f(200.0) == pytest.approx(0.3, abs=1e-12)           # swollen, far below T_c
    assert f(400.0) == pytest.approx(-0.1, abs=1e-12)          # collapsed, far above
    assert f(305.15) == pytest.approx(0.1)                     # midpoint at T_c
    assert f(1e6) == pytest.approx(-0.1) and f(-1e6) == pytest.approx(0.3)   # no overflow
    T = np.linspace(295.0, 315.0, 21)
    h = 1e-5
    fd = (f(T + h) - f(T - h)) / (2 * h)
    assert np.allclose(logistic_slope(T, 0.3, -0.1, 305.15, 2.0), fd, rtol=1e-6)
    assert np.all(np.diff(f(T)) < 0)                           # deswells on heating


def test_strain_is_counted_from_the_preparation_state():
    g = gel(**LOGISTIC)
    f = lambda T: float(logistic_strain(T, 0.3, -0.1, 305.15, 2.0))   # noqa: E731
    assert np.allclose(g.stimulus_strain(0.0), 0.0)            # stress-free as prepared
    assert np.allclose(g.stimulus_strain(1.0), f(293.15) - f(318.15))
    assert np.allclose(g.stimulus_strain(5.0), g.stimulus_strain(1.0))   # held after ramp
    mid = g.stimulus_strain(0.5)
    assert np.allclose(mid, f(0.5 * (318.15 + 293.15)) - f(318.15))
    rate = g.stimulus_strain_rate(0.3)
    fd = (g.stimulus_strain(0.3 + 1e-6) - g.stimulus_strain(0.3 - 1e-6)) / 2e-6
    assert np.allclose(rate, fd, rtol=1e-5)
    assert np.allclose(g.stimulus_strain_rate(2.0), 0.0)
    eps, _ = g.eigenstrain(1.0)
    u = g.stimulus_strain(1.0)
    assert np.allclose(eps, u + 0.5 * u * u)                   # the core's Green strain


def test_table_interpolates_and_holds():
    table = [[293.15, 0.2], [303.15, 0.1], [318.15, 0.0], [333.15, -0.15]]
    g = gel(law="table", table=table,
            programme=TemperatureProgramme([0.0, 1.0, 2.0], [318.15, 298.15, 340.0]))
    assert g.free_strain_at(298.15) == pytest.approx(0.15)     # half-way 20 → 30 °C
    assert g.free_strain_at(325.65) == pytest.approx(-0.075)
    assert g.free_strain_at(250.0) == pytest.approx(0.2)       # held below the table
    assert g.free_strain_at(400.0) == pytest.approx(-0.15)     # and above
    assert np.allclose(g.stimulus_strain(1.0), 0.15)
    assert np.allclose(g.stimulus_strain(2.0), -0.15)          # 340 K: beyond the table
    assert g.temperature(1.5) == pytest.approx(0.5 * (298.15 + 340.0))


def test_modulus_follows_the_transition_when_asked():
    g = gel(law="logistic", u_low=0.1, u_high=-0.1, T_c=305.15, width=1.0, E_high=2.0,
            programme=TemperatureProgramme.ramp(280.0, 340.0, 1.0))
    assert g.moduli(0.0)[0] == pytest.approx(0.1, rel=1e-6)    # swollen: E
    assert g.moduli(1.0)[0] == pytest.approx(2.0, rel=1e-6)    # collapsed: E_high
    assert gel(**LOGISTIC).moduli(0.5)[0] == 0.1


def _table(d):
    return Table(d, file="m.toml", prefix="materials.gel")


def test_reads_from_a_model_file_table():
    cls = plugin_manager().materials.get("thermo_hydrogel")
    assert cls is ThermoHydrogel
    t = _table({"model": "thermo_hydrogel", "E": 0.2, "nu": 0.4, "law": "table",
                "table": [[293.15, 0.1], [333.15, -0.1]], "T_start": 313.15,
                "T_end": 293.15})
    t.string("model")                 # read by the model file before the material
    g = cls.from_table("gel", t, ".")
    assert g.law == "table" and g.T_ref == 313.15
    assert np.allclose(g.stimulus_strain(1.0), 0.1 - 0.0)      # f(40 °C) = 0 on this table
    d = g.describe()
    assert d["T_end_K"] == 293.15 and d["kind"] == "thermo_hydrogel"


@pytest.mark.parametrize("fields, message", [
    ({"law": "logistic", "u_low": 0.1, "u_high": 0.0, "width": 2.0}, "T_c"),
    ({"law": "table", "table": [[300.0, 0.1], [290.0, 0.0]]}, "strictly increasing"),
    ({"law": "table", "table": [[300.0, 0.1]]}, "at least two"),
    ({"law": "table", "table": [[290.0, 0.1], [300.0, -1.5]]}, "> -1"),
    ({"law": "logistic", "u_low": 0.1, "u_high": 0.0, "T_c": 305.0, "width": 2.0,
      "T_start": 300.0, "T_end": 310.0, "programme": [[0, 300], [1, 310]]}, "either"),
    ({"law": "logistic", "u_low": 0.1, "u_high": 0.0, "T_c": 305.0, "width": 2.0,
      "T_start": 300.0, "T_end": 310.0, "colour": "red"}, "unknown field"),
])
def test_errors_name_the_field(fields, message):
    base = {"model": "thermo_hydrogel", "E": 0.2, "nu": 0.4, "T_start": 300.0,
            "T_end": 310.0}
    base.update(fields)
    if "programme" in fields:
        base.pop("T_start"), base.pop("T_end")
        base.update(T_start=300.0)
    with pytest.raises(UserError) as err:
        t = _table(base)
        t.string("model")
        ThermoHydrogel.from_table("gel", t, ".")
    assert message in str(err.value) and "m.toml" in str(err.value)

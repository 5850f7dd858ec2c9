"""docs/plugins.md on what the core asks a material (issue 17 item 8): the thermal example
(``moduli(t)`` and the shared temperature programme) works as the page says, and
``stimulus_strain_rate`` matters only for the ``paper`` integrator.

References: a free strip of a material whose free strain is uniform expands stress-free
by exactly 1 + α ΔT (its viscous part is zero throughout); the moduli are the closed form
E e^(−s ΔT); the implicit integrator never uses the eigenstrain's rate (its BDF2
formula differences the eigenstrain itself), so a wrong rate leaves it bit for bit the
same, while the paper's RK23 puts the rate into the Kelvin–Voigt stress.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import fourdp
from fourdp.fe.constitutive import lame
from fourdp.modelfile import load_model

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "docs" / "examples"

MODEL = """
[materials.gel]
model = "thermal_softening"
E = 0.3
nu = 0.45
viscosity = 0.03
density = {density}
alpha = 2.0e-3
softening = 0.02
programme = [[0.0, 293.15], [{ramp}, 333.15]]

[geometry]
length = 10.0
layers = [ {{ name = "gel", thickness = 1.0, material = "gel" }} ]

[mesh]
nodes = [5, 3]
element = "quad4"

[[constraints]]
kind = "fix"
nodes = "left"
axes = ["x"]

[[constraints]]
kind = "fix"
nodes = "left_bottom"
axes = ["y"]

[time]
end = {end}
frames = 3
"""


@pytest.fixture(autouse=True)
def no_env_plugins(monkeypatch):
    monkeypatch.delenv("FOURDP_PLUGINS", raising=False)


def model_file(tmp_path, density=1.1e-9, ramp=30.0, end=40.0) -> Path:
    path = tmp_path / "thermal.toml"
    path.write_text(MODEL.format(density=density, ramp=ramp, end=end), encoding="utf-8")
    return path


def test_the_page_shows_the_thermal_example():
    page = (ROOT / "docs" / "plugins.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", page, re.S)
    assert (EXAMPLES / "thermal_softening.py").read_text(encoding="utf-8") in blocks
    assert "only the `paper` integrator" in page and "TemperatureProgramme" in page


def test_thermal_example_expands_by_alpha_dT_and_softens_with_the_programme(tmp_path):
    spec = load_model(model_file(tmp_path), fourdp.plugin_manager([EXAMPLES]))
    result = spec.model.simulate(spec.times, spec.options)
    X, x = spec.model.mesh.X, result.final
    assert x == pytest.approx(X * (1 + 2.0e-3 * 40.0), abs=1e-9)      # 20 → 60 °C: ΔT = 40 K
    for t in (0.0, 15.0, 40.0):
        dT = min(t, 30.0) / 30.0 * 40.0
        E = 0.3 * math.exp(-0.02 * dT)
        st = spec.model.material_state(t)
        lam, mu = lame(E, 0.45, plane_stress=False)
        assert st.mu == pytest.approx(mu) and st.lam == pytest.approx(lam)
        assert st.tau == pytest.approx(0.03 / E)                     # c/E(T) grows


class WrongRate:
    """Mixin: a stimulus_strain_rate ten times too large."""

    def stimulus_strain_rate(self, t):
        return 10.0 * super().stimulus_strain_rate(t)


def with_wrong_rate(spec):
    for mat in spec.model.materials:
        mat.__class__ = type("Wrong" + type(mat).__name__, (WrongRate, type(mat)), {})
    return spec


def test_stimulus_strain_rate_matters_only_for_the_paper_integrator(tmp_path):
    """A time-scaled strip (density 1e-3 tonne/mm³, heated in 2 s) that the paper's RK23
    can run: with a rate ten times too large the implicit run is bit for bit the same,
    the paper run is not."""
    path = model_file(tmp_path, density=1e-3, ramp=2.0, end=2.0)
    plugins = fourdp.plugin_manager([EXAMPLES])
    for integrator, same in (("implicit", True), ("paper", False)):
        runs = []
        for wrong in (False, True):
            spec = load_model(path, plugins)
            spec.options.integrator = integrator
            if wrong:
                with_wrong_rate(spec)
                assert "Wrong" in type(spec.model.materials[0]).__name__
            runs.append(spec.model.simulate(spec.times, spec.options).positions)
        if same:
            assert np.array_equal(runs[0], runs[1]), integrator
        else:
            assert np.abs(runs[0] - runs[1]).max() > 1e-3, integrator

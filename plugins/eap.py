"""Electro-active (EAP) hydrogel: the paper's five-layer gradient-swelling model (Fig. 4 b).

Under a voltage the ions in the gel migrate toward one electrode and water follows them
(paper, Fig. 4 a: water follows the hydrogen ions, which move toward the cathode), so the
gel swells more on the cathode side than on the anode side and bends away from the
cathode. The paper models this by cutting the gel into five layers through its thickness,
each swelling linearly in time over the stimulus, with a layer-to-layer gradient set by
one number, the gradient swelling factor (GSF) c_g. It does not write the formula out;
the one used here, consistent with Fig. 4(b), is

    u_k(t) = (k − 1) · c_g · min(t, T) / T,      k = 1 (anode side) … n (cathode side),

the same free engineering strain on all three local axes (isotropic swelling), with T the
stimulus duration and n = 5 layers. So at the end of the stimulus the five layers swell by
0, c_g, 2 c_g, 3 c_g and 4 c_g: c_g is the step between neighbouring layers, and the
cathode-side layer swells 4 c_g. After t = T the strain is held. The core turns u_k into
the eigenstrain u + ½u² (paper eqs. 6–9), as for every material.

The stimulus conditions — ``voltage`` (V), ``duration`` T (s) and ``temperature`` (K) —
are inputs: the paper's assumption is that gels of one recipe share c_g *under the same
conditions*, so c_g is calibrated per condition (one calibration experiment, Step 2 of the
paper's gripper design) and the conditions are recorded with it. Only ``duration`` enters
the formula; voltage and temperature are recorded so that a c_g is never reused under a
different condition unnoticed (:func:`same_condition`).

A model gives each of the n layers its own material table of this kind, the same c_g,
E, ν and conditions in all of them, and its ``layer`` index (1 at the anode face)::

    [materials.eap_3]
    model = "eap_hydrogel"
    layer = 3            # of layers = 5; the anode-side layer is 1
    layers = 5
    E = 0.07385          # MPa (73.85 kPa, measured)
    nu = 0.45
    viscosity = 0.007385 # MPa·s
    density = 1.1e-9     # tonne/mm³
    c_g = 0.0484         # gradient swelling factor (−), calibrated for the condition below
    voltage = 20.0       # V
    duration = 90.0      # s
    temperature = 298.15 # K (25 °C)

Because c_g then sits in n tables, a calibration varies them together: one design
variable with ``paths = [...]`` (all five layers' c_g), so that
``studyctl design --write-calibration`` writes the same c_g into every layer.
"""

from __future__ import annotations

import numpy as np

import fourdp
from fourdp.errors import UserError

LAYERS = 5


def layer_strain(t, layer: int, c_g: float, duration: float) -> np.ndarray:
    """The free engineering strain u_k(t) = (k − 1) c_g min(t, T)/T of layer k (1-based),
    for one time or an array of times; 0 before the stimulus starts."""
    s = np.clip(np.asarray(t, float), 0.0, duration) / duration
    return (layer - 1) * c_g * s


class EAPHydrogel(fourdp.Material):
    """One layer of an electro-active hydrogel under a constant voltage (module docstring)."""

    kind = "eap_hydrogel"

    def __init__(self, name, *, c_g, layer, layers=LAYERS, duration=90.0, voltage=20.0,
                 temperature=298.15, **common):
        super().__init__(name, **common)
        if c_g < 0:
            raise UserError(f"c_g must be >= 0, got {c_g:g}")
        if not 1 <= layer <= layers:
            raise UserError(f"layer must be between 1 and layers = {layers}, got {layer}")
        if duration <= 0:
            raise UserError(f"duration must be > 0, got {duration:g}")
        self.c_g = float(c_g)
        self.layer = int(layer)
        self.layers = int(layers)
        self.duration = float(duration)
        self.voltage = float(voltage)
        self.temperature = float(temperature)

    def stimulus_strain(self, t: float) -> np.ndarray:
        return np.full(3, float(layer_strain(t, self.layer, self.c_g, self.duration)))

    def stimulus_strain_rate(self, t: float) -> np.ndarray:
        rate = (self.layer - 1) * self.c_g / self.duration if 0.0 <= t < self.duration else 0.0
        return np.full(3, rate)

    @property
    def condition(self) -> tuple[float, float, float]:
        """(voltage V, duration s, temperature K): what a calibrated c_g belongs to."""
        return self.voltage, self.duration, self.temperature

    @classmethod
    def from_table(cls, name, table, base_dir):
        common = cls.common_fields(table)
        layers = table.integer("layers", LAYERS, minimum=1)
        layer = table.integer("layer", minimum=1)
        if layer > layers:
            raise table.error("layer", f"must be between 1 and layers = {layers}, got {layer}")
        obj = cls(name,
                  c_g=table.number("c_g", nonnegative=True),
                  layer=layer, layers=layers,
                  duration=table.number("duration", positive=True),
                  voltage=table.number("voltage", positive=True),
                  temperature=table.number("temperature", positive=True),
                  **common)
        table.finish()
        return obj

    def describe(self) -> dict:
        d = super().describe()
        d.update(c_g=self.c_g, layer=self.layer, layers=self.layers,
                 gradient="u_k(t) = (k - 1) c_g min(t, T)/T, k = 1 (anode) .. n (cathode)",
                 voltage_V=self.voltage, duration_s=self.duration,
                 temperature_K=self.temperature)
        return d


def same_condition(materials) -> tuple[float, tuple[float, float, float]]:
    """Check that the EAP layers of a model share c_g and the stimulus condition and
    return (c_g, (voltage, duration, temperature)); a UserError names the odd layer."""
    eap = [m for m in materials if isinstance(m, EAPHydrogel)]
    if not eap:
        raise UserError("the model has no eap_hydrogel material")
    first = eap[0]
    for m in eap[1:]:
        if m.c_g != first.c_g:
            raise UserError(f"EAP layers disagree on c_g: {first.name} has {first.c_g:g}, "
                            f"{m.name} has {m.c_g:g}; one gel, one c_g")
        if m.condition != first.condition:
            raise UserError(f"EAP layers disagree on the stimulus condition (V, s, K): "
                            f"{first.name} {first.condition}, {m.name} {m.condition}")
        if (m.E, m.nu, m.viscosity) != (first.E, first.nu, first.viscosity):
            raise UserError(f"EAP layers disagree on E, nu or viscosity: {first.name} and "
                            f"{m.name}")
    return first.c_g, first.condition


@fourdp.hookimpl
def fourdp_register_materials():
    return [EAPHydrogel]


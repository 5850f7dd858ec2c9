"""Built-in candidate missing physics for ``studyctl diagnose``, one class per effect.

Each transforms the model file's merged tables; parameters are few (one to three) with
ranges scaled to the model. "Active" materials are those with a stimulus strain.

=============================  ===========================================================
candidate                      what it adds (parameters)
=============================  ===========================================================
``gravity``                    self-weight along −y (g = 9810 mm/s², known) in a fluid
                               of density ρ_f (``fluid_density``, tonne/mm³: 0 in air):
                               ``[[loads]] kind = "gravity"`` plus ``[[terms]] kind =
                               "buoyancy"``, each material's net weight (ρ_i − ρ_f) g
``clamp_compliance``           every ``fix`` constraint becomes a compliant clamp
                               (``[[terms]] kind = "rigid_jaw"``): a rigid jaw of
                               translational stiffness k_t (``stiffness``, N/mm) and
                               rotational stiffness k_θ about the clamped face's centroid
                               (``rotational``, N·mm/rad), holding the face in a grip
                               (``grip``, N/mm, shared equally by the nodes); the old bed
                               of springs K: k_t = grip = K, k_θ = K·mean |r|²
``onset_delay``                the stimulus starts late: material ``delay`` (s)
``second_time_constant``       hydrogel swelling in two stages, both time constants and
                               the weight free: ``tau1``, ``tau2`` (s), ``weight2``
``swelling_gradient``          the active layer split into its element rows, u∞ varying
                               linearly through the thickness (c: top − bottom, as a
                               fraction of the mean u∞)
``diffusion_limited_swelling`` water diffusing through the active layer (c_t = D c_yy,
                               the exposed face following the nominal kinetics, no flux
                               at the bonded face): each element row of the layer a
                               strain table of its mean c(t) (``diffusivity`` D, mm²/s)
``viscous_retardation``        the active material's viscosity × s
``rigid_plane``                floor contact (``[[terms]] kind = "rigid_plane"``) at a
                               distance d below the part's bottom face (``offset``, mm),
                               a foundation of modulus ``stiffness`` k_f (N/mm³)
``swelling_anisotropy``        u∞ = u·(1 + 2β) along the print direction, u·(1 − β) across
                               it (same first-order volume swelling; β dimensionless)
``swelling_scale``             a scale error in the calibrated free strain (× s): u∞ of a
                               hydrogel, c_g of an EAP gel, the u(T) table of a thermo gel
``stiffness_scale``            a scale error in the active material's E (× s)
=============================  ===========================================================
"""

from __future__ import annotations

import copy
import math

import numpy as np

import fourdp
from fourdp.diagnose import Candidate, Parameter
from fourdp.fe.mesh import layer_intervals

G_EARTH = 9810.0          # mm/s²


def tables(data: dict, key: str) -> list[dict]:
    """An array of tables (``[[key]]``); a single ``[key]`` table counts as one."""
    value = data.get(key) or []
    return [value] if isinstance(value, dict) else list(value)


def _u_inf(mat: dict) -> np.ndarray:
    u = np.asarray(mat["u_inf"], float).ravel()
    return np.repeat(u, 3) if u.size == 1 else u


#: the fields that hold a material's free-strain magnitude, by model: a hydrogel's u∞
#: (vector or scalar), an EAP gel's gradient swelling factor c_g, a thermo-responsive
#: gel's strain table [[T, u], ...] (its u column)
STRAIN_FIELDS = ("u_inf", "c_g", "table")


def _strain_field(mat: dict) -> str | None:
    return next((f for f in STRAIN_FIELDS if f in mat), None)


def _scale_strain(mat: dict, factor: float) -> None:
    """Multiply a material's free strain by ``factor``, whichever field holds it."""
    f = _strain_field(mat)
    if f == "u_inf":
        mat["u_inf"] = (_u_inf(mat) * factor).tolist()
    elif f == "c_g":
        mat["c_g"] = float(mat["c_g"]) * factor
    elif f == "table":             # [[T or t, u], ...] or [[t, u_x, u_y, u_z], ...]
        mat["table"] = [[float(r[0])] + [float(u) * factor for u in r[1:]]
                        for r in mat["table"]]


def _hydrogels(ctx, data, exponential=True) -> list[str]:
    names = []
    for name in ctx.active_in(data):
        mat = data["materials"][name]
        if mat.get("model") == "hydrogel" and "u_inf" in mat and \
                (not exponential or mat.get("swelling", "exponential") == "exponential"):
            names.append(name)
    return names


class ActiveMaterialChange(Candidate):
    """One parameter that changes every active material (and the copies other candidates
    made of it) the same way: a subclass says how (:meth:`change`)."""

    def applies(self, ctx):
        return None if ctx.active else "no material has a stimulus strain"

    def change(self, mat: dict, value: float) -> None:
        """Change one material's table ``mat`` for the parameter's ``value``."""
        raise NotImplementedError

    def apply(self, data, values, ctx):
        (value,) = values.values()
        for name in ctx.active_in(data):
            self.change(data["materials"][name], value)
        return data


class ActiveMaterialFactor(ActiveMaterialChange):
    """A factor on one field of every active material: one parameter ``scale``, nominal
    1, log-uniform over ``RANGE``; a subclass names the field (``QUANTITY``)."""

    #: (lower, upper, start) of the factor
    RANGE: tuple[float, float, float] = (0.5, 2.0, 1.1)
    #: the scaled quantity in words ("E of the active material")
    QUANTITY = ""

    def parameters(self, ctx):
        lower, upper, start = self.RANGE
        return [Parameter("scale", "1", lower, upper, start, log=True, nominal=1.0,
                          description=f"factor on {self.QUANTITY}")]

    def describe(self, values):
        return f"{self.QUANTITY} × {values['scale']:.4g}"


class Gravity(Candidate):
    name = "gravity"
    title = "gravity (self-weight, with buoyancy)"
    explanation = ("The model leaves out the part's own weight, less the buoyancy of the "
                   "fluid it sits in: a soft strip sags (or floats up) under its net "
                   "weight, before and during the stimulus.")
    measurement = ("Record the part before the stimulus, or turned over (gravity reversed): "
                   "only the net weight changes sign; weigh the fluid's density.")

    def applies(self, ctx):
        for load in tables(ctx.data, "loads"):
            if load.get("kind") == "gravity":
                return "the model already has gravity"
        return None

    @staticmethod
    def _densities(ctx) -> list[float]:
        return sorted({float(m.density) for m in ctx.model.materials})

    def parameters(self, ctx):
        rho = self._densities(ctx)
        return [Parameter("fluid_density", "tonne/mm³", 0.0, rho[-1], 0.0,
                          nominal=rho[0] if len(rho) == 1 else None,
                          description="density of the fluid around the part (0: air; "
                                      "water 1e-9); each material weighs (ρ − ρ_f) g")]

    def apply(self, data, values, ctx):
        g = [0.0] * ctx.model.mesh.dim
        g[1] = -G_EARTH
        data["loads"] = tables(data, "loads") + [{"kind": "gravity", "g": g}]
        if values["fluid_density"] > 0:
            data["terms"] = tables(data, "terms") + [
                {"kind": "buoyancy", "fluid_density": float(values["fluid_density"]),
                 "g": list(g)}]
        return data

    def note(self, ctx):
        rho = self._densities(ctx)
        if len(rho) == 1:
            return ""
        return (f"the part's densities differ ({', '.join(f'{r:.3g}' for r in rho)} "
                f"tonne/mm³): no fluid density cancels every material's weight, so the "
                f"nominal model is not reached exactly")

    def describe(self, values):
        rho = values["fluid_density"]
        where = "in air" if rho <= 0 else \
            f"in a fluid of density {rho:.4g} tonne/mm³ ({rho * 1e9:.3g} g/cm³)"
        return f"self-weight (g = {G_EARTH:g} mm/s² along −y) {where}"


class ClampCompliance(Candidate):
    """A compliant clamp: a rigid jaw on a compliant mount, holding the part's face in a
    compliant grip (``[[terms]] kind = "rigid_jaw"``). The jaw's translational
    (``stiffness``, N/mm) and rotational (``rotational``, N·mm/rad, about the clamped
    face's centroid) resistance to the rigid motion of the held face, and the grip's
    (``grip``, N/mm, shared equally by the held nodes) to the face deforming and sliding
    in it; all infinite for the nominal rigid clamp. The old spring bed of K is
    stiffness = grip = K, rotational = K · mean |r|²; a rigid jaw on a soft mount is a
    stiff grip. The jaw feels only the net force and moment the part
    puts on it: without a load (swelling alone) only the grip shows, under a load
    (self-weight, contact) all three."""

    name = "clamp_compliance"
    title = "compliance of the clamp (support)"
    explanation = ("The clamp is not rigid: the jaw translates and turns about the held "
                   "face under the load the part puts on it, and the face can deform and "
                   "slide in a compliant grip, so the error grows toward the tip.")
    measurement = ("Track markers on the clamp itself or right at the clamped end: a "
                   "compliant support moves there, a rigid one does not.")

    #: the translational range in units of E_max · width (N/mm): a soft mount (a foam or
    #: silicone pad under a strip of a fraction of a gram) to rigid
    STIFFNESS = (1e-4, 1e3)
    #: the grip's range, same units: up to 10⁴ (10³ per node of a ten-node face, well
    #: above an element's own stiffness: effectively rigid); it starts stiff (10³: a jaw
    #: that holds the face as it is), the fit's global phase tries soft ones
    GRIP = (1e-4, 1e4)
    #: the rotational range in units of E_max · width · h³ (N·mm/rad), h the part's
    #: thickness: from a near-hinge (a strip's own EI/L is ≈ 3e-3 of it) to rigid
    ROTATIONAL = (1e-5, 1e2)

    def _fixes(self, ctx):
        return [i for i, c in enumerate(tables(ctx.data, "constraints"))
                if c.get("kind") == "fix"]

    def applies(self, ctx):
        return None if self._fixes(ctx) else "the model has no fix constraint"

    def _arm2(self, ctx) -> float:
        """mean |r|² (mm²) of the clamped nodes about their centroid (the first clamp): a
        grip of k_t shared equally by them turns with k_t · mean |r|² — a bed of springs."""
        model = ctx.model
        for g in model.constraints.groups:
            if g.kind == "fix":
                X = model.mesh.X[np.unique(g.dofs // model.mesh.dim)]
                r = X - X.mean(axis=0)
                return max(float(np.mean(np.sum(r * r, axis=1))), 1e-12)
        return 1.0

    def parameters(self, ctx):
        k = ctx.stiffness_scale()
        model = ctx.model
        h = float(np.ptp(model.mesh.X[:, 1]))
        s = max(m.E for m in model.materials) * model.width * h ** 3
        lo, hi = self.ROTATIONAL[0] * s, self.ROTATIONAL[1] * s
        start = min(max(0.1 * k * self._arm2(ctx), lo * 10), hi / 10)
        return [Parameter("stiffness", "N/mm", self.STIFFNESS[0] * k, self.STIFFNESS[1] * k,
                          0.1 * k, log=True, nominal=None,
                          description="translational stiffness of the jaw: the net force "
                                      "on the held face per mm of its rigid translation "
                                      "(rigid: infinite)"),
                Parameter("rotational", "N·mm/rad", lo, hi, start, log=True, nominal=None,
                          description="rotational stiffness of the jaw about the clamped "
                                      "face's centroid (rigid: infinite)"),
                Parameter("grip", "N/mm", self.GRIP[0] * k, self.GRIP[1] * k, 1e3 * k,
                          log=True, nominal=None,
                          description="stiffness of the grip on the held face against "
                                      "its deforming and sliding in it, total, shared "
                                      "equally by its nodes (rigid: infinite)")]

    def apply(self, data, values, ctx):
        dim = ctx.model.mesh.dim
        keep, terms = [], []
        groups = {g.label: g for g in ctx.model.constraints.groups if g.kind == "fix"}
        for i, c in enumerate(tables(data, "constraints")):
            if c.get("kind") != "fix":
                keep.append(c)
                continue
            axes = c.get("axes", ["x", "y", "z"][:dim])
            axes = [axes] if isinstance(axes, str) else axes
            if set(axes) >= set("xyz"[:dim]) and values.get("rotational") is not None:
                # the jaw: its rigid motion on k_t and k_θ, the face in its grip (springs
                # grip / n on its n nodes against the face's deviation from that motion);
                # without a grip value, the grip is the translational stiffness (a bed)
                terms.append({"kind": "rigid_jaw", "nodes": copy.deepcopy(c["nodes"]),
                              "stiffness": values["stiffness"],
                              "rotational": float(values["rotational"]),
                              "grip": float(values.get("grip", values["stiffness"]))})
            else:
                # without a rotational value, the clamp as a bed of springs (the jaw
                # turns on the grip's own k_t · mean |r|²), written as one; and a clamp
                # along some axes only (a roller): a bed of springs on those axes
                group = groups.get(f"constraints[{i}]")
                n_nodes = max(1, np.unique(group.dofs // dim).size) if group is not None else 1
                k = values["stiffness"] / n_nodes
                terms.append({"kind": "springs", "nodes": copy.deepcopy(c["nodes"]),
                              "stiffness": [k if a in axes else 0.0 for a in "xyz"[:dim]]})
        data["constraints"] = keep
        data["terms"] = tables(data, "terms") + terms
        return data

    def note(self, ctx):
        return ("the jaw feels only the net force and moment the part puts on it: without "
                "a load on the part (swelling alone) it does not move and only the grip "
                "shows; its translational and rotational stiffness need a load "
                "(self-weight, contact)")

    def describe(self, values):
        text = (f"a clamp of translational stiffness {values['stiffness']:.4g} N/mm and "
                f"rotational stiffness {values['rotational']:.4g} N·mm/rad")
        if "grip" in values:
            text += f", holding the face in a grip of {values['grip']:.4g} N/mm"
        return text


class OnsetDelay(ActiveMaterialChange):
    name = "onset_delay"
    title = "a delay of the stimulus onset"
    explanation = ("The stimulus reaches the part later than the recording's clock says "
                   "(water takes time to arrive, a heater to warm up): the model runs "
                   "ahead in the transient and agrees at the steady state.")
    measurement = ("Record the first seconds after the stimulus densely, or log the "
                   "stimulus itself (immersion, temperature, voltage) on the same clock.")

    def parameters(self, ctx):
        return [Parameter("delay", "s", 0.0, 0.3 * ctx.span, 0.03 * ctx.span, nominal=0.0,
                          description="time from t = 0 to the stimulus onset")]

    def change(self, mat, value):
        mat["delay"] = value

    def describe(self, values):
        return f"the stimulus starts {values['delay']:.4g} s late"


class SecondTimeConstant(Candidate):
    name = "second_time_constant"
    title = "two-mode swelling kinetics (a second time constant)"
    explanation = ("Swelling has two stages (a fast and a slow uptake), not the single "
                   "exponential of the calibration: the transient's shape is off while "
                   "the final shape agrees.")
    measurement = ("A free-swelling test of the active material alone, recorded until it "
                   "stops, shows whether one exponential fits.")

    #: tau1's range about the nominal tau
    TAU1 = (0.2, 5.0)

    def applies(self, ctx):
        return None if _hydrogels(ctx, ctx.data) else \
            "no active hydrogel with exponential swelling (u_inf, tau)"

    def parameters(self, ctx):
        tau = float(ctx.data["materials"][_hydrogels(ctx, ctx.data)[0]]["tau"])
        upper = max(2.0 * tau, min(20.0 * tau, 3.0 * ctx.span))
        return [Parameter("tau1", "s", self.TAU1[0] * tau, self.TAU1[1] * tau, tau, log=True,
                          nominal=tau, description="the first swelling time constant "
                                                   "(nominal: the calibrated tau)"),
                Parameter("tau2", "s", 0.1 * tau, upper, min(3.0 * tau, upper), log=True,
                          description="the second swelling time constant"),
                Parameter("weight2", "1", 0.0, 1.0, 0.2, nominal=0.0,
                          description="the share of u∞ swelling with tau2")]

    def apply(self, data, values, ctx):
        tau = float(ctx.data["materials"][_hydrogels(ctx, ctx.data)[0]]["tau"])
        for name in _hydrogels(ctx, data):
            mat = data["materials"][name]
            # every gel's first time constant scales as the first gel's does
            mat["tau"] = float(mat["tau"]) * values.get("tau1", tau) / tau
            mat["tau2"] = values["tau2"]
            mat["weight2"] = values["weight2"]
        return data

    def describe(self, values):
        return (f"{100 * (1 - values['weight2']):.0f}% of the swelling with a time constant "
                f"of {values['tau1']:.4g} s, {100 * values['weight2']:.0f}% with "
                f"{values['tau2']:.4g} s")


class SwellingGradient(Candidate):
    name = "swelling_gradient"
    title = "a through-thickness swelling gradient"
    explanation = ("Swelling is limited by diffusion through the thickness: the exposed "
                   "face swells more than the buried one, which bends the part more (or "
                   "less) than a uniform swelling of the same mean.")
    measurement = ("Markers on both faces of the active layer (its thickness change), or "
                   "a free-swelling test of a thick block of the active material.")
    order = 10                     # splits the layer: after the other changes

    def _rows(self, ctx) -> dict[int, int]:
        """Element rows through each active layer of the nominal mesh."""
        mesh = ctx.model.mesh
        rows = {}
        for i in ctx.active_layers(ctx.data):
            name = ctx.data["geometry"]["layers"][i]["name"]
            y = mesh.centroids()[mesh.element_sets[name], 1]
            rows[i] = len(np.unique(np.round(y / max(np.ptp(mesh.X[:, 1]), 1e-12), 9)))
        return rows

    def applies(self, ctx):
        if not ctx.active_layers(ctx.data):
            return "no layer of an active material"
        for i in ctx.active_layers(ctx.data):
            mat = ctx.data["materials"][ctx.data["geometry"]["layers"][i]["material"]]
            if _strain_field(mat) not in ("u_inf", "table"):
                return "the active material has no u_inf or strain table to vary"
        return None

    #: the fewest sublayers an active layer is split into (the mesh is refined for them)
    min_sublayers = 2

    def _mesh_nodes(self, ctx, rows):
        """Node counts that give every sublayer at least one element (the nominal counts
        when every active layer already has ``min_sublayers`` element rows or more)."""
        nodes = list(ctx.data["mesh"]["nodes"])
        least = self.min_sublayers
        if all(n >= least for n in rows.values()):
            return nodes, {i: n for i, n in rows.items()}
        subs = {i: max(n, least) for i, n in rows.items()}
        thick = []
        for i, layer in enumerate(ctx.data["geometry"]["layers"]):
            thick += [layer["thickness"] / subs[i]] * subs[i] if i in subs else [layer["thickness"]]
        order = ctx.model.mesh.family.order
        ny = nodes[1]
        while True:
            ny += order
            try:
                layer_intervals(thick, ny - 1, order)
                break
            except fourdp.UserError:
                continue
        nodes[1] = ny
        return nodes, subs

    def note(self, ctx):
        rows = self._rows(ctx)
        nodes, subs = self._mesh_nodes(ctx, rows)
        text = "; ".join(f"layer {ctx.data['geometry']['layers'][i]['name']!r} split into "
                         f"{n} sublayers" for i, n in subs.items())
        if nodes != list(ctx.data["mesh"]["nodes"]):
            text += (f"; the mesh was refined through the thickness to {nodes[0]} × "
                     f"{nodes[1]} nodes so that each sublayer has an element")
        return text

    def parameters(self, ctx):
        return [Parameter("gradient", "1", -1.0, 1.0, 0.1, nominal=0.0,
                          description="u∞(top) − u∞(bottom) of the active layer, as a "
                                      "fraction of its mean")]

    def _split(self, data, ctx, subs, make):
        """Split every active layer i of ``subs`` into subs[i] sublayers of equal
        thickness, bottom up, each a copy of the layer's material changed by
        ``make(material, i, k, n)``; drop the split materials no longer used."""
        layers = []
        for i, layer in enumerate(data["geometry"]["layers"]):
            if i not in subs:
                layers.append(layer)
                continue
            n = subs[i]
            base = data["materials"][layer["material"]]
            for k in range(n):
                mat = make(copy.deepcopy(base), i, k, n)
                mname = f"{layer['material']}__sub{i}_{k}"
                data["materials"][mname] = mat
                layers.append({"name": f"{layer['name']}__sub{k}", "thickness":
                               layer["thickness"] / n, "material": mname})
        data["geometry"]["layers"] = layers
        used = {layer["material"] for layer in layers}
        if data.get("geometry", {}).get("base"):
            used.add(data["geometry"]["base"]["material"])
        for name in [m for m in data["materials"] if m in ctx.active and m not in used]:
            del data["materials"][name]      # the split material itself is no longer used
        return data

    def apply(self, data, values, ctx):
        rows = self._rows(ctx)
        nodes, subs = self._mesh_nodes(ctx, rows)
        c = values["gradient"]

        def make(mat, i, k, n):
            _scale_strain(mat, 1.0 + c * ((k + 0.5) / n - 0.5))
            return mat
        data = self._split(data, ctx, subs, make)
        data["mesh"]["nodes"] = nodes
        return data

    def describe(self, values):
        return (f"u∞ varies through the active layer by {100 * values['gradient']:+.0f}% "
                f"of its mean (top − bottom)")


class DiffusionLimitedSwelling(SwellingGradient):
    """Swelling limited by water diffusing through the active layer's thickness.

    The water content c (0 dry … 1 at the nominal kinetics' equilibrium) obeys
    c_t = D c_yy across the layer; the exposed face follows the material's nominal
    kinetics, c = f(t) = u(t)/u∞ (its own tau, tau2/weight2 or strain table), the face
    bonded to another layer has no flux (a single layer: both faces exposed); the local
    free strain is u∞ · c(y, t). Solution: the eigenfunction series of the no-flux /
    prescribed-value slab, c = f(t) − Σ aₙ cos(λₙ s) gₙ(t), λₙ = (2n + 1)π/(2ℓ),
    aₙ = 4(−1)ⁿ/((2n + 1)π), s the distance from the no-flux plane, ℓ the diffusion length,
    with Duhamel's superposition gₙ(t) = ∫₀ᵗ f′(τ) e^(−D λₙ² (t − τ)) dτ in closed form
    (exponential modes: exactly; a strain table: exactly for its linear interpolation).
    Each element row of the layer becomes a sublayer whose strain table is its row
    average of c(t) times u∞ (the direction ratios u_x : u_y : u_z kept, the material's
    ``delay`` too), sampled from 0 to the last frame. D → ∞ is the nominal model.
    """

    name = "diffusion_limited_swelling"
    title = "diffusion-limited swelling (water diffusing through the active layer)"
    explanation = ("Water reaches the active layer through its exposed face and diffuses "
                   "through the thickness: a swelling front moves in and fades as the "
                   "layer saturates, so the exposed side swells first and the bending "
                   "follows a diffusion time h²/D rather than the calibrated kinetics.")
    measurement = ("A free-swelling test of blocks of the active material of two "
                   "thicknesses: diffusion-limited uptake slows as the thickness squared.")
    order = 11                     # after the gradient's split (composes with it)
    min_sublayers = 3
    #: D's range: 0.01·h²/span (barely any uptake over the recording) … 100·h²/τ (the
    #: slowest diffusion mode 250× faster than the kinetics: nominal)
    RANGE = (0.01, 100.0)
    MODES = 400                    # series terms (aₙ φ̄ₙ gₙ falls off as n⁻⁵)
    SAMPLES = 160                  # table rows over the recording

    def applies(self, ctx):
        layers = ctx.active_layers(ctx.data)
        if not layers:
            return "no layer of an active material"
        n = len(ctx.data["geometry"]["layers"])
        for i in layers:
            mat = ctx.data["materials"][ctx.data["geometry"]["layers"][i]["material"]]
            if mat.get("model") != "hydrogel":
                return "the active material is not a hydrogel (no water uptake)"
            if n > 1 and 0 < i < n - 1:
                return "the active layer is buried between two layers (no exposed face)"
        return None

    # -- the diffusion solution ----------------------------------------------------------
    @staticmethod
    def _exposure(i: int, n_layers: int) -> str:
        return "both" if n_layers == 1 else ("top" if i == n_layers - 1 else "bottom")

    @staticmethod
    def _kinetics(ctx, data, name, built=None):
        """The material's free strain history from 0: ("modes", [(w, τ), ...], u∞ (3,))
        for exponential kinetics, ("table", times, strains (nt, 3)) for a strain table
        (read through the material itself; ``built``: a dict caching the built model)."""
        mat = data["materials"][name]
        if mat.get("swelling", "exponential") == "exponential":
            w2 = float(mat.get("weight2", 0.0)) if mat.get("tau2") is not None else 0.0
            modes = [(1.0 - w2, float(mat["tau"]))]
            if w2:
                modes.append((w2, float(mat["tau2"])))
            return "modes", modes, _u_inf(mat)
        built = {} if built is None else built
        if "model" not in built:
            built["model"] = fourdp.build_model(data, ctx.source, ctx.plugins).model
        material = next(m for m in built["model"].materials if m.name == name)
        times, strains = material.table
        return "table", np.asarray(times, float), np.asarray(strains, float)

    @classmethod
    def row_means(cls, D: float, ell: float, bounds: np.ndarray, times: np.ndarray,
                  modes=None, surface=None) -> np.ndarray:
        """Mean c over intervals ``bounds`` (nr, 2) of s (distance from the no-flux plane,
        |s| ≤ ℓ) at ``times`` (nt,) ≥ 0: (nr, nt) — for exponential modes [(w, τ), ...]
        of f = Σ w (1 − e^(−t/τ)), or a piecewise-linear ``surface`` (values at times,
        (nt,) or (nt, m): then (nr, nt, m))."""
        n = np.arange(cls.MODES)
        lam = (2 * n + 1) * np.pi / (2.0 * ell)
        a = 4.0 * (-1.0) ** n / ((2 * n + 1) * np.pi)
        s0, s1 = np.asarray(bounds, float).T
        phi = (np.sin(np.outer(s1, lam)) - np.sin(np.outer(s0, lam))) / \
            (np.outer(s1 - s0, np.ones_like(lam)) * lam)                   # (nr, N)
        mu = D * lam * lam
        t = np.asarray(times, float)
        if modes is not None:
            f = sum(w * -np.expm1(-t / tau) for w, tau in modes)
            g = np.zeros((t.size, n.size))
            for w, tau in modes:
                r = 1.0 / tau
                lo = np.minimum(mu, r)[None, :]
                d = np.abs(mu - r)[None, :]
                tt = t[:, None]
                # (e^(−t/τ) − e^(−μt))/(μ − 1/τ), stable also at μ = 1/τ
                x = d * tt
                frac = np.where(x > 1e-12, -np.expm1(-x) / np.where(x > 1e-12, x, 1.0), 1.0)
                g += w * r * np.exp(-lo * tt) * tt * frac
            return f[None, :] - phi @ (a[:, None] * g.T)
        F = np.asarray(surface, float)
        vec = F.ndim == 2
        F2 = F if vec else F[:, None]
        g = np.zeros((n.size, F2.shape[1]))
        out = np.empty((t.size, n.size, F2.shape[1]))
        out[0] = g
        for j in range(t.size - 1):
            dt = t[j + 1] - t[j]
            e = np.exp(-mu * dt)
            slope = (F2[j + 1] - F2[j]) / dt
            g = e[:, None] * g + (-np.expm1(-mu * dt) / mu)[:, None] * slope[None, :]
            out[j + 1] = g
        c = F2[None, :, :] - np.einsum("rn,tnm->rtm", phi * a[None, :], out)
        return c if vec else c[..., 0]

    def _times(self, ctx, extra=()) -> np.ndarray:
        T = max(float(ctx.t_end), 1e-6)
        grid = np.concatenate([np.linspace(0.0, T, self.SAMPLES - 40),
                               np.geomspace(1e-4 * T, T, 40),
                               [x for x in extra if 0.0 < x < T]])
        return np.unique(np.round(grid, 12))

    def _scales(self, ctx):
        """(h: the longest diffusion length of the active layers (mm), τ: the fastest
        nominal kinetics (s))."""
        layers = ctx.data["geometry"]["layers"]
        h, tau = 0.0, np.inf
        for i in ctx.active_layers(ctx.data):
            layer = layers[i]
            ell = layer["thickness"] * (0.5 if self._exposure(i, len(layers)) == "both" else 1.0)
            h = max(h, float(ell))
            mat = ctx.data["materials"][layer["material"]]
            if mat.get("swelling", "exponential") == "exponential":
                taus = [float(mat["tau"])]
                if mat.get("tau2") is not None and float(mat.get("weight2", 0.0)) > 0:
                    taus.append(float(mat["tau2"]))
                tau = min(tau, min(taus))
            else:
                kind, times, strains = self._kinetics(ctx, ctx.data, layer["material"])
                u = np.abs(strains).max(axis=1)
                final = u[-1] if u[-1] else 1.0
                k = np.flatnonzero(u >= (1 - math.exp(-1)) * final)
                tau = min(tau, max(float(times[k[0]]) if k.size else ctx.span, 1e-3))
        if not np.isfinite(tau):
            tau = ctx.span
        return h, tau

    def parameters(self, ctx):
        h, tau = self._scales(ctx)
        lo, hi = self.RANGE[0] * h * h / ctx.span, self.RANGE[1] * h * h / tau
        hi = max(hi, 10.0 * lo)
        start = min(max(h * h / tau, lo), hi)
        return [Parameter("diffusivity", "mm²/s", lo, hi, start, log=True, nominal=None,
                          description="water diffusivity D of the active layer "
                                      "(nominal: D → ∞)")]

    def apply(self, data, values, ctx):
        D = float(values["diffusivity"])
        nominal_layers = ctx.data["geometry"]["layers"]
        already = any("__sub" in layer["name"] for layer in data["geometry"]["layers"])
        if not already:               # split each active layer into its element rows
            rows = self._rows(ctx)
            nodes, subs = self._mesh_nodes(ctx, rows)
            data = self._split(data, ctx, subs, lambda mat, i, k, n: mat)
            data["mesh"]["nodes"] = nodes
        built = {}                    # the model as it is before any table is written
        kinetics = {}
        for i in ctx.active_layers(ctx.data):
            base = nominal_layers[i]["name"]
            for sl in data["geometry"]["layers"]:
                if sl["name"].startswith(f"{base}__sub"):
                    kinetics[sl["material"]] = self._kinetics(ctx, data, sl["material"], built)
        for i in ctx.active_layers(ctx.data):
            base = nominal_layers[i]["name"]
            H = float(nominal_layers[i]["thickness"])
            exposure = self._exposure(i, len(nominal_layers))
            subs = [layer for layer in data["geometry"]["layers"]
                    if layer["name"].startswith(f"{base}__sub")]
            y = np.concatenate([[0.0], np.cumsum([float(sl["thickness"]) for sl in subs])])
            y = y * H / y[-1]                          # from the layer's bottom face
            if exposure == "top":
                ell, bounds = H, np.column_stack([y[:-1], y[1:]])
            elif exposure == "bottom":
                ell, bounds = H, np.column_stack([H - y[1:], H - y[:-1]])
            else:
                ell, bounds = H / 2, np.column_stack([y[:-1] - H / 2, y[1:] - H / 2])
            for sl, b in zip(subs, bounds):
                mat = data["materials"][sl["material"]]
                kind, p1, p2 = kinetics[sl["material"]]
                if kind == "modes":
                    times = self._times(ctx)
                    c = self.row_means(D, ell, b[None], times, modes=p1)[0]
                    strains = c[:, None] * p2[None, :]
                else:
                    times = self._times(ctx, extra=p1)
                    surface = np.array([np.interp(times, p1, p2[:, m]) for m in range(3)]).T
                    strains = self.row_means(D, ell, b[None], times, surface=surface)[0]
                for key in ("u_inf", "tau", "tau2", "weight2", "file"):
                    mat.pop(key, None)
                mat["swelling"] = "table"
                if np.allclose(strains, strains[:, :1]):
                    mat["table"] = [[float(t), float(u)] for t, u in zip(times, strains[:, 0])]
                else:
                    mat["table"] = [[float(t)] + [float(u) for u in row]
                                    for t, row in zip(times, strains)]
        return data

    def describe(self, values):
        return (f"water diffusing through the active layer with D = "
                f"{values['diffusivity']:.4g} mm²/s")


class ViscousRetardation(ActiveMaterialFactor):
    name = "viscous_retardation"
    title = "viscous retardation (a higher viscosity)"
    explanation = ("The active material is more viscous than assumed: the part follows "
                   "its stimulus with a lag, in the transient only.")
    measurement = ("A creep or stress-relaxation test of the active material gives its "
                   "viscosity directly.")
    RANGE = (0.1, 1000.0, 10.0)
    QUANTITY = "the active material's viscosity"

    def applies(self, ctx):
        if not ctx.active:
            return "no material has a stimulus strain"
        if not any(float(ctx.data["materials"][m].get("viscosity", 0.0)) > 0
                   for m in ctx.active):
            return "the active material has no viscosity to scale"
        return None

    def change(self, mat, factor):
        mat["viscosity"] = float(mat.get("viscosity", 0.0)) * factor


class RigidPlane(Candidate):
    name = "rigid_plane"
    title = "floor contact (the table, a soft or rigid floor)"
    explanation = ("The part touches a floor (the table, the container's bottom, a soft "
                   "substrate) that stops it: the model passes through where the "
                   "recording stops.")
    measurement = ("Record the floor's position in the frame, or lift the part clear of "
                   "it.")

    #: the foundation modulus k_f in units of E_max·h³/L⁴ (N/mm³; h the part's
    #: thickness, L its length), the floor as compliant as the strip is in bending
    #: (EI/(width·L⁴) up to a factor 12): from a floor that barely holds the strip
    #: (0.1×) to effectively rigid (10⁵×: the penetration under a strip's own contact
    #: load a thousandth of its deflection)
    FOUNDATION = (0.1, 1e5)

    def _scale(self, ctx) -> float:
        X = ctx.model.mesh.X
        h = max(float(np.ptp(X[:, 1])), 1e-12)
        L = max(float(np.ptp(X, axis=0).max()), 1e-12)
        return max(m.E for m in ctx.model.materials) * h ** 3 / L ** 4

    def parameters(self, ctx):
        L = float(np.ptp(ctx.model.mesh.X, axis=0).max())
        start = 0.1 * L
        rec = ctx.recording
        if rec is not None:
            lowest = ctx.model.mesh.X[:, 1].min() - np.nanmin(rec.positions[..., 1])
            if lowest > 0:
                start = min(float(lowest), 0.9 * L)
        kf = self._scale(ctx)
        lo, hi = self.FOUNDATION[0] * kf, self.FOUNDATION[1] * kf
        return [Parameter("offset", "mm", 0.0, L, start, nominal=None,
                          description="distance of the floor below the part's bottom face "
                                      "(far: no contact)"),
                Parameter("stiffness", "N/mm³", lo, hi, 1e2 * kf, log=True,
                          nominal=None,
                          description="foundation modulus of the floor: pressure per mm "
                                      "of penetration (rigid: infinite)")]

    def apply(self, data, values, ctx):
        mesh = ctx.model.mesh
        point = [0.0] * mesh.dim
        point[1] = float(mesh.X[:, 1].min()) - values["offset"]
        normal = [0.0] * mesh.dim
        normal[1] = 1.0
        floor = {"kind": "rigid_plane", "point": point, "normal": normal}
        if mesh.dim == 2:
            floor["foundation"] = float(values["stiffness"])
        else:
            # 3D: the bottom face's mean tributary area for every node
            bottom = mesh.node_set("bottom")
            area = float(np.prod(np.ptp(mesh.X[bottom][:, [0, 2]], axis=0))) / bottom.size
            floor["stiffness"] = float(values["stiffness"]) * area
        data["terms"] = tables(data, "terms") + [floor]
        return data

    def describe(self, values):
        return (f"a floor {values['offset']:.4g} mm below the part's bottom face, of "
                f"foundation modulus {values['stiffness']:.4g} N/mm³")


class SwellingAnisotropy(Candidate):
    name = "swelling_anisotropy"
    title = "anisotropic swelling (print direction)"
    explanation = ("The active material swells more along its print direction than "
                   "across it (aligned filaments), with the same volume change.")
    measurement = ("A free-swelling test that measures the active material's strain along "
                   "and across the print direction separately.")

    def applies(self, ctx):
        if not ctx.active:
            return "no material has a stimulus strain"
        if not all("u_inf" in ctx.data["materials"][m] for m in ctx.active):
            return "the active material has no u_inf"
        return None

    def parameters(self, ctx):
        return [Parameter("beta", "1", -0.45, 0.45, 0.05, nominal=0.0,
                          description="u_x = u(1 + 2β), u_y = u_z = u(1 − β) in the local "
                                      "(print) axes")]

    def apply(self, data, values, ctx):
        b = values["beta"]
        for name in ctx.active_in(data):
            mat = data["materials"][name]
            if "u_inf" in mat:
                mat["u_inf"] = (_u_inf(mat) * np.array([1 + 2 * b, 1 - b, 1 - b])).tolist()
        return data

    def describe(self, values):
        b = values["beta"]
        return f"swelling × {1 + 2 * b:.3f} along the print direction, × {1 - b:.3f} across it"


class SwellingScale(ActiveMaterialFactor):
    name = "swelling_scale"
    title = "a scale error in the calibrated swelling strain (u∞, c_g or u(T))"
    explanation = ("The calibrated free swelling strain (u∞, an EAP gel's gradient factor "
                   "c_g, or a thermo gel's u(T)) is off by a factor (a different batch, "
                   "temperature or solvent): the whole response scales.")
    measurement = ("A free-swelling test of the active material alone measures u∞ "
                   "directly.")
    RANGE = (0.5, 2.0, 1.05)
    QUANTITY = "the active material's free strain"

    def applies(self, ctx):
        if not ctx.active or not all(_strain_field(ctx.data["materials"][m])
                                     for m in ctx.active):
            return "no active material with u_inf, c_g or a strain table"
        return None

    def change(self, mat, factor):
        _scale_strain(mat, factor)


class StiffnessScale(ActiveMaterialFactor):
    name = "stiffness_scale"
    title = "a scale error in the active material's modulus E"
    explanation = ("The active material's Young's modulus is off by a factor: the "
                   "stiffness ratio of the layers, hence the bending, changes.")
    measurement = ("A tensile or indentation test of the active material measures E "
                   "directly.")
    RANGE = (0.2, 5.0, 1.1)
    QUANTITY = "E of the active material"

    def change(self, mat, factor):
        mat["E"] = float(mat["E"]) * factor


@fourdp.hookimpl
def fourdp_register_candidates():
    return [Gravity, ClampCompliance, OnsetDelay, SecondTimeConstant, SwellingGradient,
            DiffusionLimitedSwelling, ViscousRetardation, RigidPlane, SwellingAnisotropy, SwellingScale,
            StiffnessScale]

"""Built-in candidate missing physics for ``studyctl diagnose``, one class per effect.

Each transforms the model file's merged tables; parameters are few (one or two) with
ranges scaled to the model. "Active" materials are those with a stimulus strain.

==========================  ==============================================================
candidate                   what it adds (parameters)
==========================  ==============================================================
``gravity``                 ``[[loads]] kind = "gravity"`` along −y (g, mm/s²)
``clamp_compliance``        every ``fix`` constraint becomes a bed of translational springs
                            on the same nodes (total stiffness K, N/mm, shared equally):
                            the clamp yields and rotates under the bending moment
``onset_delay``             the stimulus starts late: material ``delay`` (s)
``second_time_constant``    hydrogel swelling in two stages: ``tau2`` (s), ``weight2``
``swelling_gradient``       diffusion-limited swelling: the active layer split into its
                            element rows, u∞ varying linearly through the thickness
                            (c: top − bottom, as a fraction of the mean u∞)
``viscous_retardation``     the active material's viscosity × s
``rigid_plane``             a rigid floor (``[[terms]] kind = "rigid_plane"``) at a
                            distance d below the part's bottom face
``swelling_anisotropy``     u∞ = u·(1 + 2β) along the print direction, u·(1 − β) across
                            it (same first-order volume swelling; β dimensionless)
``swelling_scale``          a scale error in the calibrated free strain (× s): u∞ of a
                            hydrogel, c_g of an EAP gel, the u(T) table of a thermo gel
``stiffness_scale``         a scale error in the active material's E (× s)
==========================  ==============================================================
"""

from __future__ import annotations

import copy

import numpy as np

import fourdp
from fourdp.diagnose import Candidate, Parameter
from fourdp.fe.mesh import layer_intervals

G_EARTH = 9810.0          # mm/s²


def _tables(data: dict, key: str) -> list[dict]:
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
    elif f == "table":
        mat["table"] = [[float(T), float(u) * factor] for T, u in mat["table"]]


def _hydrogels(ctx, data, exponential=True) -> list[str]:
    names = []
    for name in ctx.active_in(data):
        mat = data["materials"][name]
        if mat.get("model") == "hydrogel" and "u_inf" in mat and \
                (not exponential or mat.get("swelling", "exponential") == "exponential"):
            names.append(name)
    return names


class Gravity(Candidate):
    name = "gravity"
    title = "gravity (self-weight)"
    explanation = ("The model leaves out the part's own weight: a soft strip sags under "
                   "gravity, before and during the stimulus.")
    measurement = ("Record the part before the stimulus, or turned over (gravity reversed): "
                   "only self-weight changes sign.")

    def applies(self, ctx):
        for load in _tables(ctx.data, "loads"):
            if load.get("kind") == "gravity":
                return "the model already has gravity"
        return None

    def parameters(self, ctx):
        return [Parameter("g", "mm/s²", 0.0, 2.0 * G_EARTH, G_EARTH, nominal=0.0,
                          description="gravitational acceleration along −y")]

    def apply(self, data, values, ctx):
        g = [0.0] * ctx.model.mesh.dim
        g[1] = -values["g"]
        data["loads"] = _tables(data, "loads") + [{"kind": "gravity", "g": g}]
        return data

    def describe(self, values):
        return f"gravity of {values['g']:.4g} mm/s² ({values['g'] / G_EARTH:.2f} g) along −y"


class ClampCompliance(Candidate):
    name = "clamp_compliance"
    title = "compliance of the clamp (support)"
    explanation = ("The clamp is not rigid: the held nodes sit on a spring bed, so the "
                   "support yields and rotates under the bending moment, and the error "
                   "grows toward the tip.")
    measurement = ("Track markers on the clamp itself or right at the clamped end: a "
                   "compliant support moves there, a rigid one does not.")

    def _fixes(self, ctx):
        return [i for i, c in enumerate(_tables(ctx.data, "constraints"))
                if c.get("kind") == "fix"]

    def applies(self, ctx):
        return None if self._fixes(ctx) else "the model has no fix constraint"

    def parameters(self, ctx):
        k = ctx.stiffness_scale()
        return [Parameter("stiffness", "N/mm", 1e-3 * k, 1e3 * k, 0.1 * k, log=True,
                          nominal=None,
                          description="total translational stiffness of the clamp, "
                                      "shared equally by its nodes (rigid: infinite)")]

    def apply(self, data, values, ctx):
        dim = ctx.model.mesh.dim
        keep, springs = [], []
        groups = {g.label: g for g in ctx.model.constraints.groups if g.kind == "fix"}
        for i, c in enumerate(_tables(data, "constraints")):
            if c.get("kind") != "fix":
                keep.append(c)
                continue
            group = groups.get(f"constraints[{i}]")
            n_nodes = max(1, np.unique(group.dofs // dim).size) if group is not None else 1
            axes = c.get("axes", ["x", "y", "z"][:dim])
            axes = [axes] if isinstance(axes, str) else axes
            k = values["stiffness"] / n_nodes
            springs.append({"kind": "springs", "nodes": copy.deepcopy(c["nodes"]),
                            "stiffness": [k if a in axes else 0.0 for a in "xyz"[:dim]]})
        data["constraints"] = keep
        data["terms"] = _tables(data, "terms") + springs
        return data

    def describe(self, values):
        return f"a clamp of total stiffness {values['stiffness']:.4g} N/mm"


class OnsetDelay(Candidate):
    name = "onset_delay"
    title = "a delay of the stimulus onset"
    explanation = ("The stimulus reaches the part later than the recording's clock says "
                   "(water takes time to arrive, a heater to warm up): the model runs "
                   "ahead in the transient and agrees at the steady state.")
    measurement = ("Record the first seconds after the stimulus densely, or log the "
                   "stimulus itself (immersion, temperature, voltage) on the same clock.")

    def applies(self, ctx):
        return None if ctx.active else "no material has a stimulus strain"

    def parameters(self, ctx):
        return [Parameter("delay", "s", 0.0, 0.3 * ctx.span, 0.03 * ctx.span, nominal=0.0,
                          description="time from t = 0 to the stimulus onset")]

    def apply(self, data, values, ctx):
        for name in ctx.active_in(data):
            data["materials"][name]["delay"] = values["delay"]
        return data

    def describe(self, values):
        return f"the stimulus starts {values['delay']:.4g} s late"


class SecondTimeConstant(Candidate):
    name = "second_time_constant"
    title = "a second swelling time constant"
    explanation = ("Swelling has two stages (a fast and a slow uptake), not the single "
                   "exponential of the calibration: the transient's shape is off while "
                   "the final shape agrees.")
    measurement = ("A free-swelling test of the active material alone, recorded until it "
                   "stops, shows whether one exponential fits.")

    def applies(self, ctx):
        return None if _hydrogels(ctx, ctx.data) else \
            "no active hydrogel with exponential swelling (u_inf, tau)"

    def parameters(self, ctx):
        tau = float(ctx.data["materials"][_hydrogels(ctx, ctx.data)[0]]["tau"])
        upper = max(2.0 * tau, min(20.0 * tau, 3.0 * ctx.span))
        return [Parameter("tau2", "s", 0.1 * tau, upper, min(3.0 * tau, upper), log=True,
                          description="the second swelling time constant"),
                Parameter("weight2", "1", 0.0, 1.0, 0.2, nominal=0.0,
                          description="the share of u∞ swelling with tau2")]

    def apply(self, data, values, ctx):
        for name in _hydrogels(ctx, data):
            data["materials"][name]["tau2"] = values["tau2"]
            data["materials"][name]["weight2"] = values["weight2"]
        return data

    def describe(self, values):
        return (f"{100 * values['weight2']:.0f}% of the swelling with a time constant of "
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

    def _mesh_nodes(self, ctx, rows):
        """Node counts that give every sublayer at least one element (the nominal counts
        when every active layer already has two element rows or more)."""
        nodes = list(ctx.data["mesh"]["nodes"])
        if all(n >= 2 for n in rows.values()):
            return nodes, {i: n for i, n in rows.items()}
        subs = {i: max(n, 2) for i, n in rows.items()}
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

    def apply(self, data, values, ctx):
        rows = self._rows(ctx)
        nodes, subs = self._mesh_nodes(ctx, rows)
        c = values["gradient"]
        layers = []
        for i, layer in enumerate(data["geometry"]["layers"]):
            if i not in subs:
                layers.append(layer)
                continue
            n = subs[i]
            base = data["materials"][layer["material"]]
            for k in range(n):
                eta = (k + 0.5) / n
                mat = copy.deepcopy(base)
                _scale_strain(mat, 1.0 + c * (eta - 0.5))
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
        data["mesh"]["nodes"] = nodes
        return data

    def describe(self, values):
        return (f"u∞ varies through the active layer by {100 * values['gradient']:+.0f}% "
                f"of its mean (top − bottom)")


class ViscousRetardation(Candidate):
    name = "viscous_retardation"
    title = "viscous retardation (a higher viscosity)"
    explanation = ("The active material is more viscous than assumed: the part follows "
                   "its stimulus with a lag, in the transient only.")
    measurement = ("A creep or stress-relaxation test of the active material gives its "
                   "viscosity directly.")

    def applies(self, ctx):
        if not ctx.active:
            return "no material has a stimulus strain"
        if not any(float(ctx.data["materials"][m].get("viscosity", 0.0)) > 0
                   for m in ctx.active):
            return "the active material has no viscosity to scale"
        return None

    def parameters(self, ctx):
        return [Parameter("scale", "1", 0.1, 1000.0, 10.0, log=True, nominal=1.0,
                          description="factor on the active material's viscosity")]

    def apply(self, data, values, ctx):
        for name in ctx.active_in(data):
            mat = data["materials"][name]
            mat["viscosity"] = float(mat.get("viscosity", 0.0)) * values["scale"]
        return data

    def describe(self, values):
        return f"the active material's viscosity × {values['scale']:.4g}"


class RigidPlane(Candidate):
    name = "rigid_plane"
    title = "contact with a rigid plane (the table)"
    explanation = ("The part touches a rigid surface (the table, the container's floor) "
                   "that stops it: the model passes through where the recording stops.")
    measurement = ("Record the floor's position in the frame, or lift the part clear of "
                   "it.")

    def parameters(self, ctx):
        L = float(np.ptp(ctx.model.mesh.X, axis=0).max())
        start = 0.1 * L
        rec = ctx.recording
        if rec is not None:
            lowest = ctx.model.mesh.X[:, 1].min() - np.nanmin(rec.positions[..., 1])
            if lowest > 0:
                start = min(float(lowest), 0.9 * L)
        return [Parameter("offset", "mm", 0.0, L, start, nominal=None,
                          description="distance of the plane below the part's bottom face "
                                      "(far: no contact)")]

    def apply(self, data, values, ctx):
        mesh = ctx.model.mesh
        point = [0.0] * mesh.dim
        point[1] = float(mesh.X[:, 1].min()) - values["offset"]
        normal = [0.0] * mesh.dim
        normal[1] = 1.0
        data["terms"] = _tables(data, "terms") + [
            {"kind": "rigid_plane", "point": point, "normal": normal,
             "stiffness": 10.0 * ctx.stiffness_scale()}]
        return data

    def describe(self, values):
        return f"a rigid floor {values['offset']:.4g} mm below the part's bottom face"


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


class SwellingScale(Candidate):
    name = "swelling_scale"
    title = "a scale error in the calibrated swelling strain (u∞, c_g or u(T))"
    explanation = ("The calibrated free swelling strain (u∞, an EAP gel's gradient factor "
                   "c_g, or a thermo gel's u(T)) is off by a factor (a different batch, "
                   "temperature or solvent): the whole response scales.")
    measurement = ("A free-swelling test of the active material alone measures u∞ "
                   "directly.")

    def applies(self, ctx):
        if not ctx.active or not all(_strain_field(ctx.data["materials"][m])
                                     for m in ctx.active):
            return "no active material with u_inf, c_g or a strain table"
        return None

    def parameters(self, ctx):
        return [Parameter("scale", "1", 0.5, 2.0, 1.05, log=True, nominal=1.0,
                          description="factor on the active material's free strain")]

    def apply(self, data, values, ctx):
        for name in ctx.active_in(data):
            _scale_strain(data["materials"][name], values["scale"])
        return data

    def describe(self, values):
        return f"the free swelling strain × {values['scale']:.4g}"


class StiffnessScale(Candidate):
    name = "stiffness_scale"
    title = "a scale error in the active material's modulus E"
    explanation = ("The active material's Young's modulus is off by a factor: the "
                   "stiffness ratio of the layers, hence the bending, changes.")
    measurement = ("A tensile or indentation test of the active material measures E "
                   "directly.")

    def applies(self, ctx):
        return None if ctx.active else "no material has a stimulus strain"

    def parameters(self, ctx):
        return [Parameter("scale", "1", 0.2, 5.0, 1.1, log=True, nominal=1.0,
                          description="factor on E of the active material")]

    def apply(self, data, values, ctx):
        for name in ctx.active_in(data):
            mat = data["materials"][name]
            mat["E"] = float(mat["E"]) * values["scale"]
        return data

    def describe(self, values):
        return f"E of the active material × {values['scale']:.4g}"


@fourdp.hookimpl
def fourdp_register_candidates():
    return [Gravity, ClampCompliance, OnsetDelay, SecondTimeConstant, SwellingGradient,
            ViscousRetardation, RigidPlane, SwellingAnisotropy, SwellingScale,
            StiffnessScale]

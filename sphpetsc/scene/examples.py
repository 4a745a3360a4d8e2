"""Scenes of the paper's examples, shared by the case files, the tests and the benchmarks."""

from __future__ import annotations

import numpy as np

from ..app.params import Param
from ..errors import InputError
from ..sph.operators import SECOND_DERIVATIVE_SCHEMES
from .geometry import Interval

from .column import column
from .conditions import Flux, PrescribedHead
from .materials import Material, storage_coefficient
from .scene import Scene
from .soils import from_name

__all__ = ["TABLE3", "EXAMPLE1_PARAMETERS", "example1_column"]

#: Table 3 of the paper (Example 1): Gardner soil, permeability in m/day, moduli in kPa.
TABLE3 = dict(height=3.0, k_sat=1.0, alpha=2.0, S_sat=1.0, S_res=0.23, porosity=0.4,
              K_w=2.0e6, K_s=2.0e5)


#: the case parameters of the Example 1 cases (``@parameters(**EXAMPLE1_PARAMETERS, q=...)``)
EXAMPLE1_PARAMETERS = dict(
    dx=Param("m", "particle spacing", gt=0, le=0.3, valid="0 < dx <= 0.3 (10 particles or more "
             "over the 3 m column)"),
    t_end=Param("day", "simulated time", gt=0),
    n_out=Param("", "output times after t = 0", ge=1, integer=True),
    scheme=Param("", "second-derivative scheme of eq. (57)", choices=SECOND_DERIVATIVE_SCHEMES),
)


def example1_column(*, q: float, dx: float = 0.02, t_end: float = 5.0, n_out: int = 10,
                    output_times=None, name: str = "example1",
                    boundary: str = "particles", specific_storage: float | None = None) -> Scene:
    """The paper's Example 1 (Section 5.1): a 3 m Gardner-soil column over a water table.

    ``boundary="particles"`` (the paper's layout): particles every ``dx`` from z = 0 to
    z = 3 m, plus three layers of prescribed-head boundary particles below the water table
    (H = 0, Section 4a); the particles at z = 0 and z = 3 m carry a full volume, half of it
    outside the column. ``boundary="reflected"``: particles at the centres of cells of
    3 m / round(3 m / dx) that tile the column exactly; the water table acts at z = 0 through
    three reflected prescribed-head particles below it
    (:meth:`~sphpetsc.problem.SeepageProblem._setup_reflected`), and the flux through three
    reflected copies above the surface
    (:meth:`~sphpetsc.problem.SeepageProblem._setup_flux_images`). Initially h = -z (equilibrium with the water
    table); from t = 0 a flux ``q`` (m/day, > 0 infiltration, < 0 evaporation) at the top
    particle, with the ponding switch (h <= 0). ``specific_storage`` (1/m): None for the
    compressibilities of Table 3 (eq. 30), 0 for the rigid soil of the Srivastava & Yeh
    solution (the compressibility alone moves h by ~3e-4 m at t = 0.5 day: the exact
    solution's model has none).
    """
    if boundary not in ("particles", "reflected"):
        raise InputError(f"example 1 column: boundary = {boundary!r}; valid: 'particles', "
                         f"'reflected'")
    p = TABLE3
    for what, value, ok, valid in (
            ("dx", dx, 0 < dx <= p["height"] / 10, f"0 < dx <= {p['height'] / 10:g} m"),
            ("t_end", t_end, 0 < t_end < np.inf, "0 < t_end < inf"),
            ("n_out", n_out, float(n_out).is_integer() and n_out >= 1, "an integer >= 1"),
            ("q", q, bool(np.isfinite(q)) if not callable(q) else True, "finite")):
        if not ok:
            raise InputError(f"example 1 column: {what} = {value!r} is invalid; valid: {valid}")
    # ---- Soil ---------------------------------------------------------------------------------
    soil = from_name("gardner", S_sat=p["S_sat"], S_res=p["S_res"], alpha=p["alpha"])
    material = Material(soil=soil, k_sat=p["k_sat"], porosity=p["porosity"], dim=1,
                        storage=(storage_coefficient(p["K_w"], p["K_s"], p["porosity"])
                                 if specific_storage is None else float(specific_storage)),
                        k_unit="m/day", name="Table 3")
    times = (np.linspace(0.0, t_end, n_out + 1)[1:] if output_times is None
             else np.asarray(output_times, float))
    probes = {"surface": [p["height"]], "mid": [p["height"] / 2]}
    if boundary == "reflected":  # cells tiling [0, 3 m]; the conditions act at the faces
        return column(height=p["height"], dx=dx, material=material, name=name,
                      bottom=PrescribedHead(H=0.0), top=Flux(q=q, ponding=True),
                      initial=lambda x: -x[:, -1], output_times=times, probes=probes)
    # ---- Particles (the paper's layout) ------------------------------------------------------
    z = dx * np.arange(-3, int(round(p["height"] / dx)) + 1)
    water_table, top = z <= 0.5 * dx, z >= p["height"] - 0.5 * dx
    scene = Scene(points=z[:, None], volumes=dx, h=1.3 * dx, name=name,
                  boundaries={"water_table": water_table, "top": top},
                  initial=lambda x: -x[:, -1], output_times=times, probes=probes,
                  domain=Interval(0.0, p["height"]))
    scene.set_material(0, material)
    # ---- Boundary conditions --------------------------------------------------------------------
    scene.add_condition("water_table", PrescribedHead(H=0.0))
    scene.add_condition("top", Flux(q=q, ponding=True))
    return scene

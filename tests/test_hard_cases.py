"""Issue 5, deliverable 3: hard cases stay numerically stable (short CI versions).

The seven cases of ``cases/hard_*.py`` (full versions: ``bench/hard_cases.py`` →
docs/hard-cases.md), each run with the integrators listed in its ``TEST_INTEGRATORS``:

1. dry_infiltration: ponded infiltration into h0 = -10 m (Table 1 Ex. 4 soil, g_n = 2.286);
2. saturation: a column filling from below until saturated (C̃ → C_l);
3. contrast_dam: 10⁹ permeability contrast (clay core) on multi-resolution Voronoi particles;
4. anisotropy: k_x/k_y = 100 rotated by 30° (k_xy ≠ 0);
5. random_particles: unrelaxed random particles;
6. evaporation: h = -100 m at the surface;
7. seepage_switch: a seepage face that switches on and off.

Criteria per case × integrator: finite heads; heads inside the bounds of the maximum /
comparison principle (each case's ``bounds``; tolerance below); water balance < 1e-6 for the
mass-conservative implicit forms; error vs the case's reference (exact steady state or a finer
dt) below a stated tolerance; recovery from a forced failure (oversized first dt, small
``-snes_max_it``). Known failures are ``xfail(strict=True)`` with the measured numbers — they
are solver findings (docs/hard-cases.md), not tuned away.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "cases"))
import hard_common  # noqa: E402

NAMES = ["dry_infiltration", "saturation", "contrast_dam", "anisotropy", "random_particles",
         "evaporation", "seepage_switch"]


def load(name):
    path = ROOT / "cases" / f"hard_{name}.py"
    spec = importlib.util.spec_from_file_location(f"hard_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


_CACHE: dict = {}


def results(name):
    """Run a case once per session: reference, every TEST integrator, the forced failure."""
    if name not in _CACHE:
        mod = load(name)
        params = dict(mod.TEST)
        ref = mod.reference(params)
        rows = {}
        for integrator, method in mod.TEST_INTEGRATORS:
            p = {**params, **getattr(mod, "EXPLICIT", {})} if integrator == "explicit" \
                else params
            row = hard_common.evaluate(mod, integrator, method, p, reference=ref)
            rows[row["integrator"]] = row
        forced = None
        if name not in FORCED_XFAIL:
            sim, s = hard_common.forced_failure(mod, params)
            forced = {"summary": s, "finite": bool(np.isfinite(sim.h_final).all()),
                      "error": ref(sim)}
        _CACHE[name] = {"module": mod, "rows": rows, "forced": forced, "ref": ref}
    return _CACHE[name]


def _pairs():
    out = []
    for name in NAMES:
        mod = load(name)
        for integrator, method in mod.TEST_INTEGRATORS:
            out.append((name, integrator if method is None else method))
    return out


PAIRS = _pairs()

# ---- tolerances (measured values of the short versions in the comments) ------------------------
#: bound tolerance (m) of h against the case's bounds; measured violation in the comment
BOUND_TOL = {
    "dry_infiltration": 1e-6,  # measured 7.6e-8 (implicit; SNES tolerance), 2.3e-8 explicit
    "saturation": 1e-6,  # measured 0
    "contrast_dam": 1e-6,  # measured 0
    "anisotropy": 2e-3,  # rotated tensor, no discrete max principle: measured 8.0e-4 Picard,
    #                      7.0e-4 modified Picard, 0 Newton, 3.4e-3 explicit (see xfail)
    "random_particles": 1e-6,  # measured 0
    "evaporation": 1e-6,  # measured 0
    "seepage_switch": 1e-3,
}
#: error vs reference per case (and integrator where it differs)
ERR_TOL = {
    # front depth vs Newton at dt_max/10 (m); measured 1.9e-4 Picard, 1.5e-4 mod. Picard,
    # 5.1e-4 Newton (its larger steps); explicit 0.27 (xfail)
    "dry_infiltration": 2e-3,
    # max |h - exact steady| (m), dx = 0.05: measured 9.9e-3 for every implicit method
    # (the prescribed layers hold H_b below z = 0: an O(dx) shift of the boundary)
    "saturation": 1.5e-2,
    # max |H - H_steady| on the shells (m) at 20 s: measured 7e-5 Picard, 1.0e-4 others
    "contrast_dam": 1e-3,
    # max |h - h_ref| vs Newton at dt_max/10 (m): measured 2.1e-3 Picard, 2.5e-3 mod. Picard,
    # 1.7e-2 Newton (dt grows to dt_max quickly); explicit 2.1e-2 with the pair-k step of
    # eq. (66) (0.108 with each particle's own k)
    "anisotropy": 3e-2,
    # relative error of the infiltrated volume vs the 1D column
    "random_particles": 0.15,
    # max |h - h_ref| vs Newton at dt_max/10 (m): measured 6.7e-3 Picard, 7.9e-3 mod. Picard,
    # 1.7e-2 Newton
    "evaporation": 3e-2,
    # max |h - h_ref| vs Newton at dt_max/10 (m): measured 1.2e-4 explicit, 6.9e-4 Picard,
    # 9.4e-4 modified Picard, 9.3e-4 Newton
    "seepage_switch": 2e-2,
}

#: known failures: (case, integrator, criterion) -> reason with the measured numbers
XFAIL = {
    ("dry_infiltration", "explicit", "reference"):
        "eq. (66) dt from the particle's own k: the dry particles next to the ponded layers "
        "(k_r = 2e-7) allow dt = the output interval, while their pair k is (k_i + k_j)/2 = "
        "0.5; the first step overshoots: front 0.59 m vs 0.32 m, balance error 7.7e-2",
    ("contrast_dam", "modified-picard", "balance"):
        "scheme lian2021 (eq. 57 with its first-derivative correction) is not conservative "
        "across the 1e9 k jump on multi-resolution Voronoi particles: balance error 1.7e-3 "
        "(espanol-revenga: 8.9e-11, test_contrast_dam_balance_with_conservative_scheme)",
    ("contrast_dam", "newton", "balance"): "as modified Picard: measured 1.7e-3",
    ("random_particles", "explicit", "reference"):
        "unrelaxed random particles lose accuracy (not stability): infiltrated volume 45 % "
        "below the 1D column (measured 0.445; lattice 0.095, relaxed Voronoi 0.25, same n)",
    ("random_particles", "newton", "reference"): "measured 0.453 (see explicit)",
}


def _check(name, integrator, criterion, ok, msg):
    reason = XFAIL.get((name, integrator, criterion))
    if reason is not None:
        if ok:
            pytest.fail(f"XPASS (strict): {name}/{integrator}/{criterion} now passes: {msg}")
        pytest.xfail(reason)
    assert ok, msg


@pytest.mark.parametrize("name,integrator", PAIRS)
def test_heads_finite_and_bounded(name, integrator):
    row = results(name)["rows"][integrator]
    assert row["ok_run"], row.get("error_message")
    assert row["finite"]
    v = row["bound_violation"]
    _check(name, integrator, "bounds", v <= BOUND_TOL[name],
           f"bound violation {v:.3g} m > {BOUND_TOL[name]:g}")


@pytest.mark.parametrize("name,integrator",
                         [p for p in PAIRS if p[1] in ("modified-picard", "newton")])
def test_mixed_form_water_balance(name, integrator):
    """The physical balance: storage change against the water booked at the boundaries."""
    row = results(name)["rows"][integrator]
    b = row["balance"]
    _check(name, integrator, "balance", b < 1e-6, f"balance error {b:.3g} >= 1e-6")


@pytest.mark.parametrize("name,integrator",
                         [p for p in PAIRS if p[1] in ("modified-picard", "newton")])
def test_mixed_form_conserves_the_discrete_system(name, integrator):
    """Without the spatial scheme's own source (sum V_i div_i over moving particles minus the
    booked boundary pair fluxes), the mixed form conserves the discrete system - the property
    of the modified Picard method (Celia et al. 1990) - on every case, contrast dam included
    (measured 1.2e-10 modified Picard, 6.9e-12 Newton there; Picard's h form: 2.3e-2)."""
    row = results(name)["rows"][integrator]
    b = row["balance_discrete"]
    assert b is not None and b < 1e-6, f"discrete balance error {b}"


@pytest.mark.parametrize("name,integrator", PAIRS)
def test_matches_reference(name, integrator):
    res = results(name)
    row = res["rows"][integrator]
    if name == "contrast_dam" and integrator == "explicit":
        pytest.skip("explicit runs to 0.5 s only (stability); the reference is the steady state")
    e = row["error"]
    _check(name, integrator, "reference", e <= ERR_TOL[name],
           f"error {e:.3g} > {ERR_TOL[name]:g} ({res['ref'].what})")


#: cases whose forced failure cannot be produced (none left: where the Newton iteration count
#: does not fall with dt - saturation, contrast_dam, seepage_switch - the case forces the
#: failure with the head-change acceptance test -seepage_dh_max instead of -snes_max_it)
FORCED_XFAIL: dict = {}


@pytest.mark.parametrize("name", NAMES)
def test_recovers_from_forced_failure(name):
    if name in FORCED_XFAIL:
        pytest.xfail(FORCED_XFAIL[name])
    f = results(name)["forced"]
    s = f["summary"]
    assert s["rejected_steps"] >= 1
    assert f["finite"]
    # the forced run (modified Picard) keeps the balance of the unforced one: < 1e-5
    # (measured <= 1.2e-6, evaporation), or within 2x where the scheme itself is not
    # conservative (contrast_dam, lian2021: 1.7e-3 unforced, TEST)
    rows = results(name)["rows"]
    unforced = rows["modified-picard"]["balance"] if "modified-picard" in rows else 0.0
    assert s["water_balance_error"] < max(1e-5, 2 * unforced)
    # the recovered run gives the answer of the unforced implicit runs (within the tolerance)
    best = min(r["error"] for k, r in results(name)["rows"].items() if k != "explicit")
    assert abs(f["error"] - best) <= ERR_TOL[name]


def test_saturation_explicit_dt_collapses():
    """Eq. (66) at t = 0 (unsaturated) over eq. (66) saturated: measured 54 for Table 1 C_l
    (2.09e-2 1/m) with the pair-permeability step (216 with each particle's own k, which
    over-estimated the unsaturated step); water compressibility alone (1.77e-6 1/m) makes it
    ~1.2e4 times worse."""
    row = results("saturation")["rows"]["newton"]
    assert row["dt_ratio"] > 30
    assert row["seepage_out"] > 0  # the face is active at the end: saturated to the top


def test_contrast_dam_balance_with_conservative_scheme():
    """The balance error of the contrast dam comes from scheme lian2021: espanol-revenga
    conserves water to solver tolerance on the same particles (measured 8.9e-11)."""
    mod = load("contrast_dam")
    _, s = hard_common.run(mod, "implicit", "modified-picard", dict(mod.TEST, t_end=2.0),
                           {"seepage_scheme": "espanol-revenga"})
    assert s["water_balance_error"] < 1e-6


def test_random_particle_error_is_the_disorder():
    """The same 1D infiltration on a lattice of 200 particles: infiltrated volume within 10 %
    of the 1D column (measured 0.095: the tagged top band holds h = 0 up to 0.75 dx deep)."""
    from sphpetsc.sph.generators import generate
    from sphpetsc.scene.geometry import Domain

    mod = load("random_particles")
    res = results("random_particles")
    mod.particles = lambda n, seed=0: generate(
        "lattice", Domain.rectangle(0.0, 0.0, mod.WIDTH, mod.HEIGHT), spacing=0.05)
    sim, _ = hard_common.run(mod, "implicit", "newton", dict(mod.TEST))
    err_lattice = res["ref"](sim)
    assert err_lattice < 0.12
    assert res["rows"]["newton"]["error"] > 2 * err_lattice


_IMAGES: dict = {}


def _random_with_images():
    """The random-particle case with its heads at the faces (``boundary="reflected"``),
    TEST size, Newton: run once."""
    if not _IMAGES:
        mod = load("random_particles")
        params = dict(mod.TEST, boundary="reflected")
        row = hard_common.evaluate(mod, "implicit", "newton", params,
                                   reference=mod.reference(params))
        _IMAGES.update(row)
    return _IMAGES


def test_random_particles_images_cut_the_volume_error():
    """Images at the faces of the unrelaxed random set: the infiltrated volume within 5 % of
    the finite-volume column (measured 0.021, against 0.447 with the heads on the tagged first
    row), and the discrete system conserves (measured 1.7e-8)."""
    row = _random_with_images()
    assert row["ok_run"] and row["finite"]
    assert row["error"] < 0.05
    assert results("random_particles")["rows"]["newton"]["error"] > 5 * row["error"]
    assert row["balance_discrete"] < 1e-6


@pytest.mark.xfail(strict=True, reason="odd images (2 H_b - H_k) put a negative coefficient "
                   "on H_k: not monotone on a random set; measured 5.2e-3 m above h = 0")
def test_random_particles_images_keep_the_bounds():
    assert _random_with_images()["bound_violation"] <= 1e-3


@pytest.mark.parametrize("integrator", ["explicit"])
def test_seepage_face_switches_on_and_off(integrator):
    row = results("seepage_switch")["rows"][integrator]
    per = np.array(row["seepage_per_interval"])
    assert per[0] <= 1e-12 or per.max() > 0  # inactive at first or not at all
    assert row["switched_on"], per
    assert row["switched_off"], per

"""Analytical references: Gardner steady state, Srivastava & Yeh (1991), reference-data loaders."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import quad, simpson

from sphpetsc.analysis import analytic
from sphpetsc.analysis.analytic import gardner_steady_state
from sphpetsc.scene.soils import InvalidParameterError, from_name

# The reference tables are rounded to 6 decimals: an exact evaluation of the formula differs
# from them by at most half a unit in the last place.
TABLE_ROUNDING = 0.5e-6


def _derivative(f, x, step):
    """Fourth-order central difference."""
    return (-f(x + 2 * step) + 8 * f(x + step) - 8 * f(x - step) + f(x - 2 * step)) / (12 * step)


# ------------------------------------------------------------------------- Gardner steady state


@pytest.mark.parametrize("q", [0.1, 0.9, 0.0, -0.002, -0.0024])
def test_steady_state_has_constant_darcy_flux(q):
    """K(psi) (dpsi/dz + 1) = q for the Example 1 soil (k_sat 1, alpha 2, L = 3)."""
    k_sat, alpha = 1.0, 2.0
    z = np.linspace(0.01, 2.99, 150)

    def psi(x):
        return gardner_steady_state(x, q=q, k_sat=k_sat, alpha=alpha)

    soil = from_name("gardner", alpha=alpha, S_sat=1.0, S_res=0.23)
    flux = k_sat * soil.relative_permeability(psi(z)) * (_derivative(psi, z, 2e-4) + 1.0)
    np.testing.assert_allclose(flux, q, rtol=0, atol=1e-11 * k_sat)
    assert gardner_steady_state(0.0, q=q, k_sat=k_sat, alpha=alpha) == 0.0


def test_steady_state_zero_flux_is_hydrostatic():
    z = np.linspace(0.0, 3.0, 31)
    np.testing.assert_allclose(gardner_steady_state(z, q=0.0, k_sat=1.0, alpha=2.0), -z, atol=1e-14)
    np.testing.assert_allclose(
        gardner_steady_state(z, q=0.0, k_sat=1.0, alpha=2.0, psi0=0.5), 0.5 - z, atol=1e-14
    )


def test_steady_state_evaporation_limit():
    limit = analytic.gardner_evaporation_limit(k_sat=1.0, alpha=2.0, height=3.0)
    assert limit == pytest.approx(1.0 / (np.exp(6.0) - 1.0), rel=1e-14)
    assert limit == pytest.approx(2.4849e-3, rel=1e-4)
    gardner_steady_state(3.0, q=-0.999 * limit, k_sat=1.0, alpha=2.0)
    with pytest.raises(InvalidParameterError, match="evaporation limit"):
        gardner_steady_state(3.0, q=-1.001 * limit, k_sat=1.0, alpha=2.0)


# ------------------------------------------------------------------------- Srivastava & Yeh


def test_eigenvalues_match_reference_and_brackets():
    lam = analytic.srivastava_yeh_eigenvalues(10.0, 400)
    np.testing.assert_allclose(
        lam[:5], [0.26536624, 0.54543538, 0.83913455, 1.14086265, 1.44698680], atol=6e-9
    )
    n = np.arange(1, 401)
    assert np.all(((n - 0.5) * np.pi / 10.0 < lam) & (lam < n * np.pi / 10.0))
    # relative root error |f| / (|f'| lambda) of f = sin(10 l) + 2 l cos(10 l)
    f = np.sin(lam * 10.0) + 2.0 * lam * np.cos(lam * 10.0)
    df = 12.0 * np.cos(lam * 10.0) - 20.0 * lam * np.sin(lam * 10.0)
    assert np.max(np.abs(f) / (np.abs(df) * lam)) < 1e-14


def test_reproduces_case_a_psi_table():
    table = analytic.load_srivastava_yeh_psi()
    assert table.psi.shape == (21, 8)
    np.testing.assert_array_equal(table.t, [0.0, 0.1, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0])
    psi = analytic.srivastava_yeh_case_a().pressure_head(table.z[:, None], table.t[None, :])
    max_error = np.max(np.abs(psi - table.psi))  # measured 4.94e-7 cm
    assert max_error <= TABLE_ROUNDING + 1e-12


def test_reproduces_case_a_flux_table():
    table = analytic.load_srivastava_yeh_flux()
    flux = analytic.srivastava_yeh_case_a().water_table_flux(table.t)
    max_error = np.max(np.abs(flux - table.flux))  # measured 4.82e-7 cm/h
    assert max_error <= TABLE_ROUNDING + 1e-12


def test_truncation_is_converged():
    """The adaptive term count agrees with a series taken until its terms underflow."""
    solution = analytic.srivastava_yeh_case_a()
    assert solution.eigenvalue_count(0.1) == 33
    many_terms = dataclasses.replace(solution, tolerance=1e-300)
    assert many_terms.eigenvalue_count(0.1) > 100
    z = np.linspace(0.0, 10.0, 101)[:, None]
    t = np.array([0.1, 0.3, 1.0, 4.0])
    np.testing.assert_allclose(
        solution.relative_conductivity(z, t),
        many_terms.relative_conductivity(z, t),
        rtol=0,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        solution.water_table_flux(t), many_terms.water_table_flux(t), rtol=0, atol=1e-12
    )
    with pytest.raises(InvalidParameterError, match="max_eigenvalues"):
        dataclasses.replace(solution, max_eigenvalues=20).pressure_head(5.0, 0.1)


def test_initial_state_and_broadcasting():
    solution = analytic.srivastava_yeh_case_a()
    z = np.linspace(0.0, 10.0, 11)
    initial = solution.steady_state(z, final=False)
    np.testing.assert_array_equal(solution.pressure_head(z, 0.0), initial)
    assert solution.pressure_head(z[:, None], np.array([0.0, 1.0, 2.0])).shape == (11, 3)
    grid = solution.pressure_head(z[:, None], np.array([0.0, 1.0, 2.0]))
    np.testing.assert_array_equal(grid[:, 2], solution.pressure_head(z, 2.0))
    assert np.ndim(solution.pressure_head(3.0, 1.0)) == 0
    np.testing.assert_array_equal(solution.pressure_head(0.0, [0.5, 1.0, 5.0]), 0.0)
    with pytest.raises(InvalidParameterError, match="t="):
        solution.pressure_head(z, -1.0)


def test_satisfies_richards_equation():
    r"""(theta_s - theta_r) dK^/dt = K_s (K^_zz / alpha + K^_z); eq. (12b) = Darcy flux at z=0."""
    solution = analytic.srivastava_yeh_case_a()
    d_theta, k_sat, alpha = 0.34, 1.0, 1.0
    z = np.linspace(1.0, 9.0, 17)[:, None]
    t = np.array([0.5, 1.0, 3.0])[None, :]

    def K(zz, tt=t):
        return solution.relative_conductivity(zz, tt)

    step = 3e-3
    dK_dt = _derivative(lambda tt: K(z, tt), t, step)
    dK_dz = _derivative(K, z, step)
    stencil = -K(z + 2 * step) + 16 * K(z + step) - 30 * K(z) + 16 * K(z - step) - K(z - 2 * step)
    d2K_dz2 = stencil / (12 * step**2)
    rhs = k_sat * (d2K_dz2 / alpha + dK_dz)
    assert np.max(np.abs(rhs)) > 0.1
    np.testing.assert_allclose(d_theta * dK_dt, rhs, rtol=0, atol=1e-8)
    # eq. (12b) is the Darcy flux K_s (K^_z / alpha + K^) at z = 0 (the formula extends to z < 0)
    flux_darcy = k_sat * (_derivative(lambda zz: K(zz, t[0]), 0.0, 1e-3) / alpha + K(0.0, t[0]))
    np.testing.assert_allclose(solution.water_table_flux(t[0]), flux_darcy, rtol=0, atol=1e-11)


def test_water_balance():
    r"""\int theta dz (t) - \int theta dz (0) = \int_0^t (q_B - q(0, t')) dt'."""
    solution = analytic.srivastava_yeh_case_a()
    z = np.linspace(0.0, 10.0, 4001)
    t_quiet = 0.02  # before it the water table sees q_A (checked below)
    assert abs(solution.water_table_flux(t_quiet) - 0.1) < 1e-13
    for t in (0.5, 2.0, 5.0):
        stored = simpson(solution.water_content(z, t), x=z)
        stored -= simpson(solution.water_content(z, 0.0), x=z)
        outflow, _ = quad(
            lambda tp: float(solution.water_table_flux(tp)),
            t_quiet,
            t,
            epsabs=1e-13,
            epsrel=1e-13,
            limit=200,
        )
        outflow += 0.1 * t_quiet
        assert stored == pytest.approx(0.9 * t - outflow, abs=1e-11)


@pytest.mark.parametrize("case", ["infiltration", "evaporation"])
def test_example1_tends_to_gardner_steady_state(case):
    solution = analytic.example1_solution(case)
    q_b = analytic.EXAMPLE1[case]
    z = np.linspace(0.0, 3.0, 151)
    np.testing.assert_allclose(analytic.example1_pressure_head(z, 0.0, case=case), -z, atol=1e-14)
    steady = gardner_steady_state(z, q=q_b, k_sat=1.0, alpha=2.0)
    # 5 days (the paper's run): within 1e-6 m of the steady state; 15 days: round-off
    assert np.max(np.abs(solution.pressure_head(z, 5.0) - steady)) < 1e-6
    np.testing.assert_allclose(solution.pressure_head(z, 15.0), steady, atol=1e-12)
    np.testing.assert_allclose(solution.water_table_flux(15.0), q_b, atol=1e-14)
    # far from it at half a day
    assert np.max(np.abs(solution.pressure_head(z, 0.5) - steady)) > 0.1


def test_example1_parameters():
    solution = analytic.example1_solution("evaporation")
    assert (solution.theta_s, solution.theta_r) == pytest.approx((0.4, 0.092), rel=1e-14)
    assert solution.height == 3.0 and solution.q_initial == 0.0 and solution.q_final == -0.002
    assert solution.steady_state(3.0) == pytest.approx(np.log(-0.002 + 1.002 * np.exp(-6.0)) / 2.0)
    with pytest.raises(InvalidParameterError, match="case='drainage'"):
        analytic.example1_solution("drainage")


def test_rejects_bad_parameters():
    base = analytic.srivastava_yeh_case_a()
    with pytest.raises(InvalidParameterError, match="theta_r, theta_s"):
        dataclasses.replace(base, theta_r=0.5)
    with pytest.raises(InvalidParameterError, match="alpha=0"):
        dataclasses.replace(base, alpha=0.0)
    with pytest.raises(InvalidParameterError, match="evaporation limit"):
        dataclasses.replace(base, q_final=-0.01)


# ------------------------------------------------------------------------- loaders


def test_polubarinova_kochina_dam_table():
    dam = analytic.load_polubarinova_kochina_dam()
    assert list(dam) == ["L", "H1", "H2", "seepage_face", "exit_elevation", "Q_over_K"]
    assert dam["L"].size == 7
    np.testing.assert_array_equal(dam["L"][:6], 1.62)
    np.testing.assert_array_equal(dam["H1"][:6], 3.22)
    np.testing.assert_allclose(dam["exit_elevation"], dam["H2"] + dam["seepage_face"], atol=1.01e-6)
    dupuit = (dam["H1"] ** 2 - dam["H2"] ** 2) / (2 * dam["L"])
    np.testing.assert_allclose(dam["Q_over_K"], dupuit, atol=TABLE_ROUNDING + 1e-12)


def test_missing_reference_file_lists_search_path():
    with pytest.raises(FileNotFoundError, match="SPHPETSC|reference"):
        analytic.reference_file("no_such_file.csv")

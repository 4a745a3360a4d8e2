"""Kernel unit tests: normalisation, gradient moments, derivative consistency, registry."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from sphpetsc.errors import InputError
from sphpetsc.sph.kernels import KERNELS, get_kernel

SPHERE = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}  # surface of the unit sphere in d dims


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_integral_is_one(name, dim):
    k = get_kernel(name, dim)
    h = 0.37
    val, _ = quad(lambda r: k.value(r, h) * SPHERE[dim] * r ** (dim - 1), 0, 2 * h,
                  points=[h], epsabs=1e-14, epsrel=1e-13)
    assert val == pytest.approx(1.0, abs=1e-10)


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_gradient_moment_is_identity(name, dim):
    """int (x'-x)^m d/dx^n W(|x-x'|) dx' = delta^mn, i.e. -(S_d/d) int r^d W'(r) dr = 1."""
    k = get_kernel(name, dim)
    h = 0.81
    val, _ = quad(lambda r: -SPHERE[dim] / dim * r**dim * k.dwdr(r, h), 0, 2 * h, points=[h],
                  epsabs=1e-14, epsrel=1e-13)
    assert val == pytest.approx(1.0, abs=1e-10)


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_derivative_matches_finite_difference(name, dim):
    k = get_kernel(name, dim)
    h = 0.5
    r = np.linspace(0.01, 2 * h - 0.01, 97)
    eps = 1e-6
    fd = (k.value(r + eps, h) - k.value(r - eps, h)) / (2 * eps)
    assert np.allclose(k.dwdr(r, h), fd, rtol=1e-6, atol=1e-8 / h ** (dim + 1))


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_compact_support_and_gradient_direction(name):
    k = get_kernel(name, 2)
    h = 1.0
    assert np.all(k.value(np.array([2.0, 2.5, 10.0]), h) == 0.0)
    assert np.all(k.dwdr(np.linspace(0.01, 1.99, 50), h) < 0)
    dx = np.array([[0.3, -0.4]])  # x_i - x_j
    g = k.gradient(dx, h)
    # grad_i W points from i towards j (W decreases with distance)
    assert np.dot(g[0], dx[0]) < 0
    assert np.all(k.gradient(np.zeros((1, 2)), h) == 0.0)


def test_cubic_is_paper_eq34():
    k = get_kernel("cubic", 2)
    h = 1.0
    a = 15 / (7 * math.pi)
    assert k.value(0.0, h) == pytest.approx(a * 2 / 3)
    assert k.value(1.0, h) == pytest.approx(a / 6)
    assert k.value(1.5, h) == pytest.approx(a * 0.5**3 / 6)
    assert get_kernel("cubic", 1).value(0.0, 2.0) == pytest.approx(2 / 3 / 2.0)


def test_unknown_kernel_lists_names():
    with pytest.raises(InputError, match="cubic"):
        get_kernel("gaussian", 2)

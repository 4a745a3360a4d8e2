"""Slow, obviously-correct pairwise SPH sums that mirror the paper's equations.

Each function loops over particles i and their neighbours j (brute-force distances) and
evaluates the formula exactly as printed, with no shared code from ``sphpetsc.operators``
except the kernel functions. Used to check the vectorised/assembled operators.
"""

import numpy as np

from sphpetsc.sph.kernels import get_kernel


def _neighbours(x, h, i):
    r = np.linalg.norm(x - x[i], axis=1)
    hij = 0.5 * (h[i] + h)
    js = np.flatnonzero((r < 2 * hij) & (np.arange(len(x)) != i))
    return js, hij[js]


def _grad_w(k, x, i, j, hij):
    """nabla_i W_ij = dW/dr (x_i - x_j)/r."""
    d = x[i] - x[j]
    r = np.linalg.norm(d)
    return k.dwdr(r, hij) * d / r


def _L(k, x, V, h, i):
    """Eq. (36): L_i = [sum_j V_j nabla_i W_ij (x) r_ji]^-1."""
    dim = x.shape[1]
    M = np.zeros((dim, dim))
    js, hs = _neighbours(x, h, i)
    for j, hij in zip(js, hs):
        M += V[j] * np.outer(_grad_w(k, x, i, j, hij), x[j] - x[i])
    return np.linalg.inv(M)


def gradient(x, V, h, f, kernel="cubic"):
    k = get_kernel(kernel, x.shape[1])
    out = np.zeros_like(x)
    for i in range(len(x)):
        L = _L(k, x, V, h, i)
        js, hs = _neighbours(x, h, i)
        for j, hij in zip(js, hs):
            out[i] += V[j] * (f[j] - f[i]) * (L @ _grad_w(k, x, i, j, hij))
    return out


def laplacian(x, V, h, f, scheme, kernel="cubic"):
    k = get_kernel(kernel, x.shape[1])
    dim = x.shape[1]
    grad = gradient(x, V, h, f, kernel)
    out = np.zeros(len(x))
    for i in range(len(x)):
        js, hs = _neighbours(x, h, i)
        s, corr, K = 0.0, np.zeros(dim), 0.0
        for j, hij in zip(js, hs):
            rji = x[j] - x[i]
            F = rji @ _grad_w(k, x, i, j, hij) / (rji @ rji)  # F_hat, eq. (37)
            s += V[j] * (f[j] - f[i]) * F
            corr += V[j] * rji * F
            K += V[j] * (rji @ rji) * F / dim  # 2D: 1/2 sum V (x^2+y^2) F
        if scheme == "brookshaw":  # eq. (37)
            out[i] = 2 * s
        else:  # eq. (38)
            out[i] = 2 / K * (s - grad[i] @ corr)
    return out


def second_derivatives(x, V, h, f, scheme, kernel="cubic"):
    """Eq. (39) ('espanol-revenga') or eq. (52) ('lian2021'); columns xx, yy, xy (2D)."""
    k = get_kernel(kernel, x.shape[1])
    dim = x.shape[1]
    comps = [(0, 0), (1, 1), (0, 1)] if dim == 2 else [(0, 0)]
    grad = gradient(x, V, h, f, kernel)
    out = np.zeros((len(x), len(comps)))
    for i in range(len(x)):
        L = np.eye(dim) if scheme == "espanol-revenga" else _L(k, x, V, h, i)
        js, hs = _neighbours(x, h, i)
        for c, (m, n) in enumerate(comps):
            s, corr = 0.0, np.zeros(dim)
            for j, hij in zip(js, hs):
                rji = x[j] - x[i]
                r2 = rji @ rji
                F = rji @ (L @ _grad_w(k, x, i, j, hij)) / r2
                D = (dim + 2) * rji[m] * rji[n] / r2 - (1.0 if m == n else 0.0)
                s += V[j] * (f[j] - f[i]) * D * F
                corr += V[j] * rji * D * F
            out[i, c] = s if scheme == "espanol-revenga" else s - grad[i] @ corr
    return out


def seepage_rate(x, V, h, kxx, kyy, kxy, H, kernel="cubic"):
    """Right-hand side of eq. (57) without 1/C: sum_j V_j kbar^mn (H_j - H_i) D^mn F~ -
    k_i^mn dH_i/dr^m' sum_j V_j r^m' D^mn F~ (2D, arithmetic mean, all components)."""
    k = get_kernel(kernel, 2)
    grad = gradient(x, V, h, H, kernel)
    kk = [kxx, kyy, kxy]
    comps = [(0, 0), (1, 1), (0, 1), (1, 0)]
    out = np.zeros(len(x))
    for i in range(len(x)):
        L = _L(k, x, V, h, i)
        js, hs = _neighbours(x, h, i)
        for m, n in comps:
            kc = kk[2] if m != n else kk[m]
            s, corr = 0.0, np.zeros(2)
            for j, hij in zip(js, hs):
                rji = x[j] - x[i]
                r2 = rji @ rji
                F = rji @ (L @ _grad_w(k, x, i, j, hij)) / r2
                D = 4 * rji[m] * rji[n] / r2 - (1.0 if m == n else 0.0)
                s += V[j] * 0.5 * (kc[i] + kc[j]) * (H[j] - H[i]) * D * F
                corr += V[j] * rji * D * F
            out[i] += s - kc[i] * (grad[i] @ corr)
    return out

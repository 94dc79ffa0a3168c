"""Full spherical-harmonic gravity field (fully normalised coefficients), JAX-pure, any degree and order.

Potential in the body-fixed frame, with t = z/r and rho = (x + i y)/r:

    U = mu/r sum_n (R/r)^n sum_m Pt_nm(t) [C_nm Re(rho^m) + S_nm Im(rho^m)],

where Pt_nm = P_nm(sin phi) / cos^m(phi) are the fully normalised associated Legendre functions with the
cos^m(phi) factor moved into rho^m (so nothing is singular at the poles). Pt_nm follows the standard
stable column recursion (e.g. Holmes & Featherstone 2002, J. Geodesy 76, eq. 11 and 13 without the
cos phi factors): Pt_mm = sqrt((2m+1)/(2m)) Pt_(m-1)(m-1) (Pt_11 = sqrt 3),
Pt_nm = a_nm t Pt_(n-1)m - b_nm Pt_(n-2)m, a_nm = sqrt((4n^2-1)/(n^2-m^2)),
b_nm = sqrt((2n+1)(n-m-1)(n+m-1)/((2n-3)(n^2-m^2))). The recursion runs over degree n in a `lax.scan`
with all orders m as one vector.

The acceleration is the analytic gradient of U, summed over degree first. With u = r/|r|, q = R/r and
Q_nm = C_nm Re(rho^m) + S_nm Im(rho^m), differentiating t, rho^m and r^-(n+m+1) gives

    a = mu/r^2 [ s_t (e_z - t u) - s_r u + (s_x, s_y, 0) ],
    s_t = sum q^n Pt'_nm Q_nm,  s_r = sum (n+m+1) q^n Pt_nm Q_nm,
    s_x = sum m q^n Pt_nm (C_nm Re rho^(m-1) + S_nm Im rho^(m-1)),
    s_y = sum m q^n Pt_nm (S_nm Re rho^(m-1) - C_nm Im rho^(m-1)),

where Pt'_nm = dPt_nm/dt follows the differentiated recursion (Pt'_mm = 0). The sums over degree are
carried per order through the scan (elementwise updates, no reduction inside the loop) and contracted
with rho^m once at the end: faster than `jax.grad` of the potential, and equal to it to 2e-15
(benchmarks/geopotential.py). It stays differentiable by JAX (state transition matrices).

The shipped model is EIGEN-6S to degree and order 70 (homa_jax/dynamics/data, README there), with its
time-variable low-degree terms evaluated at the epoch (`GravityField.at_epoch`).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache, partial
from importlib.resources import files

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

DATA = files("homa_jax.dynamics") / "data" / "eigen6s_70.npz"
_DAYS_PER_YEAR = 365.25


@partial(jax.tree_util.register_dataclass, data_fields=["C", "S"], meta_fields=["mu", "radius", "name"])
@dataclass(frozen=True, eq=False)
class GravityField:
    """Fully normalised C_nm, S_nm (n, m <= degree, order) of a body-fixed field with its mu and radius."""
    C: np.ndarray
    S: np.ndarray
    mu: float
    radius: float
    name: str = ""

    @property
    def degree(self) -> int:
        return self.C.shape[0] - 1

    @property
    def order(self) -> int:
        return self.C.shape[1] - 1

    def truncated(self, degree: int, order: int) -> "GravityField":
        if not (0 <= order <= degree <= self.degree and order <= self.order):
            raise ValueError(f"degree {degree}, order {order}: {self.name or 'this field'} goes to degree "
                             f"{self.degree}, order {self.order}, and order <= degree")
        return GravityField(self.C[: degree + 1, : order + 1].copy(), self.S[: degree + 1, : order + 1].copy(),
                            self.mu, self.radius, f"{self.name} {degree}x{order}")


@lru_cache(maxsize=None)
def _eigen6s_tables():
    with DATA.open("rb") as f:
        z = np.load(f)
        return {k: z[k] for k in z.files}


def eigen6s(degree: int = 70, order: int | None = None, epoch_jd: float | None = None) -> GravityField:
    """EIGEN-6S truncated to (degree, order) <= (70, 70); time-variable terms (degree <= 50: drift,
    annual and semi-annual) evaluated at the UTC Julian date `epoch_jd` (default: the model's t0, 2005.0)."""
    d = _eigen6s_tables()
    C, S = d["C"].copy(), d["S"].copy()
    if epoch_jd is not None:
        t0 = d["t0_yyyymmdd"]
        from ..time import calendar_to_jd

        jd0 = sum(calendar_to_jd(int(t0) // 10000, int(t0) // 100 % 100, int(t0) % 100))
        dt_years = (epoch_jd - jd0) / _DAYS_PER_YEAR
        w1, w2 = 2 * np.pi * dt_years / 1.0, 2 * np.pi * dt_years / 0.5
        for X in ("C", "S"):
            delta = (d[f"trnd_{X}"] * dt_years + d[f"asin1_{X}"] * np.sin(w1) + d[f"acos1_{X}"] * np.cos(w1)
                     + d[f"asin2_{X}"] * np.sin(w2) + d[f"acos2_{X}"] * np.cos(w2))
            (C if X == "C" else S)[...] += delta
    field = GravityField(C, S, float(d["mu_km3_s2"]), float(d["radius_km"]), "EIGEN-6S")
    return field.truncated(degree, degree if order is None else order)


def _recursion_coefficients(n_max: int, m_max: int):
    n = np.arange(n_max + 1, dtype=float)[:, None]
    m = np.arange(m_max + 1, dtype=float)[None, :]
    valid = m < n  # the column recursion fills m < n; sectorals (m = n) come from the diagonal
    den = np.where(valid, n * n - m * m, 1.0)
    a = np.where(valid, np.sqrt(np.where(valid, (4 * n * n - 1) / den, 0.0)), 0.0)
    b_num = (2 * n + 1) * (n - m - 1) * (n + m - 1)
    b = np.where(valid & (n >= 2), np.sqrt(np.clip(b_num, 0, None) / np.where(n >= 2, (2 * n - 3) * den, 1.0)), 0.0)
    k = np.arange(1, n_max + 1, dtype=float)
    diag = np.sqrt((2 * k + 1) / (2 * k))
    diag[0] = np.sqrt(3.0)  # Pt_11 = sqrt(3) Pt_00: the factor sqrt(2) of the order-1 normalisation
    return a, b, diag


def legendre_functions(t, n_max: int, m_max: int):
    """Pt_nm(t) = P_nm / cos^m(phi) for n <= n_max, m <= m_max, t = sin(phi): shape (..., n_max+1, m_max+1)."""
    a, b, diag = _recursion_coefficients(n_max, m_max)
    diag_full = np.concatenate([[0.0], diag])[: n_max + 1]
    onehot = np.eye(n_max + 1, m_max + 1)  # the sectoral slot m = n of degree n
    shift = np.eye(n_max + 1, m_max + 1, k=-1)  # ... and m = n - 1, where Pt_(n-1)(n-1) sits in the carry
    p0 = jnp.zeros(jnp.shape(t) + (m_max + 1,)).at[..., 0].set(1.0)

    def degree_step(carry, inputs):
        p1, p2 = carry  # Pt_(n-1), Pt_(n-2) over all orders
        a_n, b_n, diag_n, onehot_n, shift_n = inputs
        sectoral = diag_n * jnp.sum(p1 * shift_n, axis=-1, keepdims=True) * onehot_n
        p = a_n * t[..., None] * p1 - b_n * p2 + sectoral
        return (p, p1), p

    _, ps = lax.scan(degree_step, (p0, jnp.zeros_like(p0)), (a[1:], b[1:], diag_full[1:], onehot[1:], shift[1:]))
    return jnp.moveaxis(jnp.concatenate([p0[None], ps], axis=0), 0, -2)


def _powers(u, v, m_max):
    """Re and Im of rho^m = (u + i v)^m, m = 0..m_max, along a last axis. A loop: XLA recomputes an
    unrolled chain of products in every fusion that reads it, which is quadratic in m_max to compile."""
    def power(carry, _):
        re, im = carry
        return (re * u - im * v, re * v + im * u), carry

    _, (re_m, im_m) = lax.scan(power, (jnp.ones_like(u), jnp.zeros_like(u)), None, length=m_max + 1)
    return jnp.moveaxis(re_m, 0, -1), jnp.moveaxis(im_m, 0, -1)


def potential(r_body, field: GravityField):
    """Gravitational potential U (km^2/s^2, positive, central term included) at body-fixed r (..., 3) km."""
    n_max, m_max = field.degree, field.order
    x, y, z = r_body[..., 0], r_body[..., 1], r_body[..., 2]
    inv_r = 1.0 / jnp.sqrt(x * x + y * y + z * z)
    u, v = x * inv_r, y * inv_r

    re_m, im_m = (a[..., None, :] for a in _powers(u, v, m_max))
    p = legendre_functions(z * inv_r, n_max, m_max)
    per_degree = jnp.sum(p * (jnp.asarray(field.C) * re_m + jnp.asarray(field.S) * im_m), axis=-1)
    q_n = (field.radius * inv_r)[..., None] ** np.arange(n_max + 1)
    return field.mu * inv_r * jnp.sum(q_n * per_degree, axis=-1)


def acceleration(r_body, field: GravityField):
    """Gravitational acceleration (..., 3) km/s^2 in the body-fixed frame, the gradient of `potential`
    in closed form (see the module docstring)."""
    n_max, m_max = field.degree, field.order
    a, b, diag = _recursion_coefficients(n_max, m_max)
    diag_full = np.where(np.arange(n_max + 1) <= m_max, np.concatenate([[0.0], diag])[: n_max + 1], 0.0)
    x, y, z = r_body[..., 0], r_body[..., 1], r_body[..., 2]
    inv_r = 1.0 / jnp.sqrt(x * x + y * y + z * z)
    u, v, t = x * inv_r, y * inv_r, z * inv_r
    t_, q_ = t[..., None], (field.radius * inv_r)[..., None]
    m = np.arange(m_max + 1, dtype=float)
    C, S = jnp.asarray(field.C), jnp.asarray(field.S)  # arrays, or tracers where the model is traced
    p0 = jnp.zeros(jnp.shape(t) + (m_max + 1,)).at[..., 0].set(1.0)
    zero = jnp.zeros_like(p0)

    def degree_step(carry, inputs):
        # per order: Pt and Pt' of degrees n-1, n-2, q^(n-1), and the sums over degree so far of
        # q^n Pt' (C, S), q^n Pt (C, S) and (n+1) q^n Pt (C, S)
        p1, p2, dp1, dp2, qn, tc, ts, pc, ps, nc, ns = carry
        a_n, b_n, diag_n, onehot_n, shift_n, c_n, s_n, n_plus_1 = inputs
        sectoral = diag_n * jnp.sum(p1 * shift_n, axis=-1, keepdims=True) * onehot_n
        p = a_n * t_ * p1 - b_n * p2 + sectoral
        dp = a_n * (p1 + t_ * dp1) - b_n * dp2
        qn = qn * q_
        qp, qdp = qn * p, qn * dp
        return (p, p1, dp, dp1, qn, tc + qdp * c_n, ts + qdp * s_n, pc + qp * c_n, ps + qp * s_n,
                nc + n_plus_1 * qp * c_n, ns + n_plus_1 * qp * s_n), None

    carry0 = (p0, zero, zero, zero, jnp.ones_like(q_), zero, zero, p0 * C[0], p0 * S[0], p0 * C[0], p0 * S[0])
    inputs = (a[1:], b[1:], diag_full[1:], np.eye(n_max + 1, m_max + 1)[1:], np.eye(n_max + 1, m_max + 1, k=-1)[1:],
              C[1:], S[1:], np.arange(2, n_max + 2, dtype=float)[:, None])
    (*_, tc, ts, pc, ps, nc, ns), _ = lax.scan(degree_step, carry0, inputs)

    re_m, im_m = _powers(u, v, m_max)
    first = jnp.zeros_like(re_m[..., :1])
    re_m1, im_m1 = jnp.concatenate([first, re_m[..., :-1]], -1), jnp.concatenate([first, im_m[..., :-1]], -1)
    s_t = jnp.sum(tc * re_m + ts * im_m, -1)
    s_r = jnp.sum((nc + m * pc) * re_m + (ns + m * ps) * im_m, -1)
    s_x = jnp.sum(m * (pc * re_m1 + ps * im_m1), -1)
    s_y = jnp.sum(m * (ps * re_m1 - pc * im_m1), -1)
    k = field.mu * inv_r * inv_r
    return jnp.stack([k * (-s_t * t * u - s_r * u + s_x), k * (-s_t * t * v - s_r * v + s_y),
                      k * (s_t * (1.0 - t * t) - s_r * t)], -1)

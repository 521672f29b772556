"""Null-space-based behavioural control of N vessels (thesis ch. 6), in plain floats.

Configuration p = [x_1, y_1, ..., x_N, y_N] (NED). Tasks, highest priority first:
1. inter-vessel collision avoidance, sigma_o = |p_i - p_j| for every pair closer than d_o
   (6.12-6.15), v_1 = J_o^+ Lambda_o (d_o - sigma_o);
2. formation keeping, sigma_f = p_i - p_b for vessels 1..N-1 (6.16; for N = 2 the Jacobian is
   (6.21)), desired offsets and gains given in the path frame and rotated to NED (6.17-6.20);
3. barycenter path following: every vessel gets the LOS barycenter velocity (6.32-6.34) through
   J_b^+ with J_b = 1/N [I ... I] (6.49).
Composition (6.9): v_d = v_1 + (I - J_1^+ J_1) [v_2 + (I - J_2^+ J_2) v_3].

Vectors are lists of floats, matrices lists of rows. Plain floats rather than numpy: the matrices are
at most 2N x 2N, where numpy's per-call cost dominates, and every operation here is an IEEE double
product or sum in a fixed order (no BLAS kernel chosen by the CPU, no fused multiply-add), so a run
gives the same bytes on any machine.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

Vector = list[float]
Matrix = list[list[float]]


def dot(a: Sequence[float], b: Sequence[float]) -> float:
    """a . b, summed left to right."""
    acc = 0.0
    for x, y in zip(a, b, strict=True):
        acc += x * y
    return acc


SparseRows = list[list[tuple[int, float]]]


def sparse(A: Matrix) -> SparseRows:
    """A's non-zero entries per row, for the constant matrices applied every step."""
    return [[(j, a) for j, a in enumerate(row) if a != 0.0] for row in A]


def spmv(rows: SparseRows, x: Sequence[float]) -> Vector:
    """A x over the non-zero entries, left to right: the same sum as matvec (a skipped 0 x is +-0)."""
    out = []
    for row in rows:
        acc = 0.0
        for j, a in row:
            acc += a * x[j]
        out.append(acc)
    return out


def matvec(A: Matrix, x: Sequence[float]) -> Vector:
    return [dot(row, x) for row in A]


def transpose(A: Matrix) -> Matrix:
    return [list(col) for col in zip(*A, strict=True)]


def matmul(A: Matrix, B: Matrix) -> Matrix:
    cols = transpose(B)
    return [[dot(row, col) for col in cols] for row in A]


def identity(n: int) -> Matrix:
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def subtract(A: Matrix, B: Matrix) -> Matrix:
    return [[a - b for a, b in zip(ra, rb, strict=True)] for ra, rb in zip(A, B, strict=True)]


def inverse(M: Matrix) -> Matrix:
    """Gauss-Jordan with partial pivoting; ValueError for a singular matrix."""
    n = len(M)
    a = [list(row) + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(M)]
    for c in range(n):
        pivot = max(range(c, n), key=lambda r: abs(a[r][c]))
        if abs(a[pivot][c]) < 1e-300:
            raise ValueError("singular matrix")
        a[c], a[pivot] = a[pivot], a[c]
        inv_p = 1.0 / a[c][c]
        a[c] = [x * inv_p for x in a[c]]
        for r in range(n):
            if r != c and a[r][c] != 0.0:
                f = a[r][c]
                a[r] = [x - f * y for x, y in zip(a[r], a[c], strict=True)]
    return [row[n:] for row in a]


def pinv_full_row_rank(J: Matrix) -> Matrix:
    """J^+ = J^T (J J^T)^-1 (6.3), valid for a full-row-rank task Jacobian (Lemma 4.1)."""
    Jt = transpose(J)
    return matmul(Jt, inverse(matmul(J, Jt)))


def formation_jacobian(n: int) -> Matrix:
    """d(p_i - p_b)/dp for i = 1..N-1: rows 2(N-1) x 2N; for N = 2 this is (6.21)."""
    J = [[0.0] * (2 * n) for _ in range(2 * (n - 1))]
    for i in range(n - 1):
        for j in range(n):
            w = (1.0 if i == j else 0.0) - 1.0 / n
            J[2 * i][2 * j] = w
            J[2 * i + 1][2 * j + 1] = w
    return J


def barycenter_jacobian(n: int) -> Matrix:
    """J_b = 1/N [I I ... I] (6.49)."""
    return [[(1.0 / n if (j % 2) == r else 0.0) for j in range(2 * n)] for r in range(2)]


def inter_vessel_tasks(p: Sequence[float], d_o: float) -> tuple[Matrix, Vector]:
    """Active pair tasks (6.12-6.15): Jacobian rows and errors d_o - sigma_o for pairs below d_o."""
    n = len(p) // 2
    rows: Matrix = []
    errors: Vector = []
    for i in range(n):
        for j in range(i + 1, n):
            dn, de = p[2 * i] - p[2 * j], p[2 * i + 1] - p[2 * j + 1]
            dist = math.hypot(dn, de)
            if 1e-9 < dist < d_o:
                row = [0.0] * (2 * n)
                row[2 * i], row[2 * i + 1] = dn / dist, de / dist  # (6.15)
                row[2 * j], row[2 * j + 1] = -dn / dist, -de / dist
                rows.append(row)
                errors.append(d_o - dist)
    return rows, errors


@dataclass
class NsbOutput:
    velocity: Vector  # v_d, 2N
    v_collision: Vector
    v_formation: Vector
    v_path: Vector
    collision_active: bool
    formation_error_path: Vector  # sigma_f,d^p - sigma_f^p, 2(N-1)


class NullSpaceController:
    """Task composition (6.9) for N vessels with fixed formation offsets in the path frame."""

    def __init__(self, offsets_path_frame: Sequence[Sequence[float]], gains_path_frame: tuple[float, float],
                 inter_vessel_min_m: float, inter_vessel_gain: float):
        self.offsets = [(float(a), float(c)) for a, c in offsets_path_frame]  # along, cross of each vessel
        self.n = len(self.offsets)
        if self.n < 2:
            raise ValueError("formation control needs at least two vessels")
        self.gains = (float(gains_path_frame[0]), float(gains_path_frame[1]))  # diag Lambda_f^p
        self.d_o = inter_vessel_min_m
        self.lambda_o = inter_vessel_gain
        self.J_f = formation_jacobian(self.n)
        self.J_f_pinv = pinv_full_row_rank(self.J_f)
        self.N_f = subtract(identity(2 * self.n), matmul(self.J_f_pinv, self.J_f))
        self.J_b_pinv = pinv_full_row_rank(barycenter_jacobian(self.n))
        self._J_f, self._J_f_pinv, self._N_f, self._J_b_pinv = (sparse(m) for m in (self.J_f, self.J_f_pinv,
                                                                                    self.N_f, self.J_b_pinv))

    def formation_task(self, p: Sequence[float], path_angle: float, path_turn_rate: float = 0.0
                       ) -> tuple[Vector, Vector]:
        """v_2 = J_f^+ (sigma_dot_f,d + R(gamma) Lambda_f^p (sigma_f,d^p - R(gamma)^T sigma_f)) (6.17-6.20).

        The thesis takes sigma_dot_f,d = 0. With `path_turn_rate` (gamma_dot) != 0 the CLIK
        feed-forward of (6.4) is kept: sigma_dot_f,d = gamma_dot R(gamma + pi/2) sigma_f,d^p, the
        rotation of the desired offsets on an arc (an option, off by default)."""
        c, s = math.cos(path_angle), math.sin(path_angle)
        ga, gc = self.gains
        sigma = spmv(self._J_f, p)  # p_i - p_b, i = 1..N-1
        err_p: Vector = []
        task_vel: Vector = []
        for i in range(self.n - 1):
            sn, se = sigma[2 * i], sigma[2 * i + 1]
            along, cross = c * sn + s * se, -s * sn + c * se  # (6.20): R^T sigma
            oa, oc = self.offsets[i]
            ea, ec = oa - along, oc - cross  # (6.17a) desired minus actual
            ka, kc = ga * ea, gc * ec  # Lambda_f^p e
            # (6.18-6.19): R Lambda e + gamma_dot R(gamma + pi/2) sigma_f,d^p, R(gamma + pi/2) = [[-s, -c], [c, -s]]
            ff_n = path_turn_rate * (-s * oa - c * oc)
            ff_e = path_turn_rate * (c * oa - s * oc)
            err_p += [ea, ec]
            task_vel += [c * ka - s * kc + ff_n, s * ka + c * kc + ff_e]
        return spmv(self._J_f_pinv, task_vel), err_p

    def step(self, p: Sequence[float], path_angle: float, barycenter_velocity: Sequence[float],
             path_turn_rate: float = 0.0) -> NsbOutput:
        v3 = spmv(self._J_b_pinv, barycenter_velocity)  # every vessel gets v_b,d
        v2, err = self.formation_task(p, path_angle, path_turn_rate)
        inner = [a + b for a, b in zip(v2, spmv(self._N_f, v3), strict=True)]
        J_o, e_o = inter_vessel_tasks(p, self.d_o)
        if e_o:
            J_o_pinv = pinv_full_row_rank(J_o)
            v1 = matvec(J_o_pinv, [self.lambda_o * e for e in e_o])  # (6.14), sigma_o,d = d_o (6.13)
            N_o = subtract(identity(2 * self.n), matmul(J_o_pinv, J_o))
            v = [a + b for a, b in zip(v1, matvec(N_o, inner), strict=True)]  # (6.9)
        else:
            v1 = [0.0] * (2 * self.n)
            v = inner
        return NsbOutput(v, v1, v2, v3, bool(e_o), err)

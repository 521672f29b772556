"""Null-space-based behavioural control of N vessels (thesis ch. 6). Pure numpy.

Configuration p = [x_1, y_1, ..., x_N, y_N] (NED). Tasks, highest priority first:
1. inter-vessel collision avoidance, sigma_o = |p_i - p_j| for every pair closer than d_o
   (6.12-6.15), v_1 = J_o^+ Lambda_o (d_o - sigma_o);
2. formation keeping, sigma_f = p_i - p_b for vessels 1..N-1 (6.16; for N = 2 the Jacobian is
   (6.21)), desired offsets and gains given in the path frame and rotated to NED (6.17-6.20);
3. barycenter path following: every vessel gets the LOS barycenter velocity (6.32-6.34) through
   J_b^+ with J_b = 1/N [I ... I] (6.49).
Composition (6.9): v_d = v_1 + (I - J_1^+ J_1) [v_2 + (I - J_2^+ J_2) v_3].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def rot(angle: float) -> np.ndarray:
    """R(gamma) in SO(2), path frame -> NED."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def pinv_full_row_rank(J: np.ndarray) -> np.ndarray:
    """J^+ = J^T (J J^T)^-1 (6.3), valid for a full-row-rank task Jacobian (Lemma 4.1)."""
    return J.T @ np.linalg.inv(J @ J.T)


def formation_jacobian(n: int) -> np.ndarray:
    """d(p_i - p_b)/dp for i = 1..N-1: rows 2(N-1) x 2N; for N = 2 this is (6.21)."""
    J = np.zeros((2 * (n - 1), 2 * n))
    for i in range(n - 1):
        for j in range(n):
            J[2 * i: 2 * i + 2, 2 * j: 2 * j + 2] = ((1.0 if i == j else 0.0) - 1.0 / n) * np.eye(2)
    return J


def barycenter_jacobian(n: int) -> np.ndarray:
    """J_b = 1/N [I I ... I] (6.49)."""
    return np.hstack([np.eye(2) / n] * n)


def inter_vessel_tasks(p: np.ndarray, d_o: float) -> tuple[np.ndarray, np.ndarray]:
    """Active pair tasks (6.12-6.15): Jacobian rows and errors d_o - sigma_o for pairs below d_o."""
    n = len(p) // 2
    rows, errors = [], []
    for i in range(n):
        for j in range(i + 1, n):
            d = p[2 * i: 2 * i + 2] - p[2 * j: 2 * j + 2]
            dist = float(np.hypot(*d))
            if 1e-9 < dist < d_o:
                row = np.zeros(2 * n)
                row[2 * i: 2 * i + 2] = d / dist  # (6.15)
                row[2 * j: 2 * j + 2] = -d / dist
                rows.append(row)
                errors.append(d_o - dist)
    if not rows:
        return np.zeros((0, 2 * n)), np.zeros(0)
    return np.array(rows), np.array(errors)


@dataclass
class NsbOutput:
    velocity: np.ndarray  # v_d, 2N
    v_collision: np.ndarray
    v_formation: np.ndarray
    v_path: np.ndarray
    collision_active: bool
    formation_error_path: np.ndarray  # sigma_f,d^p - sigma_f^p, 2(N-1)


class NullSpaceController:
    """Task composition (6.9) for N vessels with fixed formation offsets in the path frame."""

    def __init__(self, offsets_path_frame: np.ndarray, gains_path_frame: tuple[float, float],
                 inter_vessel_min_m: float, inter_vessel_gain: float):
        self.offsets = np.asarray(offsets_path_frame, dtype=float)  # (N, 2): along, cross of each vessel
        self.n = len(self.offsets)
        if self.n < 2:
            raise ValueError("formation control needs at least two vessels")
        self.gains = np.diag(gains_path_frame)  # Lambda_f^p
        self.d_o = inter_vessel_min_m
        self.lambda_o = inter_vessel_gain
        self.J_f = formation_jacobian(self.n)
        self.J_f_pinv = pinv_full_row_rank(self.J_f)
        self.N_f = np.eye(2 * self.n) - self.J_f_pinv @ self.J_f
        self.J_b_pinv = pinv_full_row_rank(barycenter_jacobian(self.n))

    def formation_task(self, p: np.ndarray, path_angle: float, path_turn_rate: float = 0.0
                       ) -> tuple[np.ndarray, np.ndarray]:
        """v_2 = J_f^+ (sigma_dot_f,d + R(gamma) Lambda_f^p (sigma_f,d^p - R(gamma)^T sigma_f)) (6.17-6.20).

        The thesis takes sigma_dot_f,d = 0. With `path_turn_rate` (gamma_dot) != 0 the CLIK
        feed-forward of (6.4) is kept: sigma_dot_f,d = gamma_dot R(gamma + pi/2) sigma_f,d^p, the
        rotation of the desired offsets on an arc (an option, off by default)."""
        R = rot(path_angle)
        R_dot = path_turn_rate * rot(path_angle + math.pi / 2)
        sigma = self.J_f @ p  # p_i - p_b, i = 1..N-1
        err_p = np.zeros(2 * (self.n - 1))
        task_vel = np.zeros(2 * (self.n - 1))
        for i in range(self.n - 1):
            sigma_p = R.T @ sigma[2 * i: 2 * i + 2]  # (6.20)
            e = self.offsets[i] - sigma_p  # (6.17a) desired minus actual
            err_p[2 * i: 2 * i + 2] = e
            task_vel[2 * i: 2 * i + 2] = R @ (self.gains @ e) + R_dot @ self.offsets[i]  # (6.18-6.19)
        return self.J_f_pinv @ task_vel, err_p

    def step(self, p: np.ndarray, path_angle: float, barycenter_velocity: np.ndarray,
             path_turn_rate: float = 0.0) -> NsbOutput:
        v3 = self.J_b_pinv @ barycenter_velocity  # every vessel gets v_b,d
        v2, err = self.formation_task(p, path_angle, path_turn_rate)
        inner = v2 + self.N_f @ v3
        J_o, e_o = inter_vessel_tasks(p, self.d_o)
        if len(e_o):
            J_o_pinv = pinv_full_row_rank(J_o)
            v1 = J_o_pinv @ (self.lambda_o * e_o)  # (6.14), sigma_o,d = d_o (6.13)
            v = v1 + (np.eye(2 * self.n) - J_o_pinv @ J_o) @ inner  # (6.9)
        else:
            v1 = np.zeros(2 * self.n)
            v = inner
        return NsbOutput(v, v1, v2, v3, bool(len(e_o)), err)

"""Compiled steps of TruthStack (truth_stack.py): a dozen numpy calls on (A, 7) arrays cost
a small cell more than the arithmetic. Same operations in the same order as the one-arm
objects (IEEE, no fast-math), so the results are bitwise theirs."""

from __future__ import annotations

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True, "fastmath": False}
NJ = 6


@nb.njit(**JIT)
def step_state(motor, motor_target, motor_decay, link, link_target, link_decay, wear_on,
               drift, normals, wear_sigma, root, band, growth_step):  # fmt: skip
    """In place: first-order temperatures (FirstOrderTemperature.step), and on the arms
    wear_on the wear drift and band growth (Wear.apply; growth_step = growth * hours)."""
    A, L = link.shape
    for r in range(A):
        motor[r] = motor_target[r] + (motor[r] - motor_target[r]) * motor_decay[r]
        for i in range(L):
            link[r, i] = link_target[r, i] + (link[r, i] - link_target[r, i]) * link_decay[r, i]
    for r in wear_on:
        g = growth_step[r]
        for j in range(NJ):
            drift[r, j] += normals[r, j] * wear_sigma[r] * root
            band[r, j] = band[r, j] + g


@nb.njit(**JIT)
def twin_parameters(x_geometric, drift, gradient_on, link, motor, alpha, a, d, tool):
    """x_geometric + ArmTruth.gradient_offsets + the drift of the joint offsets (A, 39)."""
    A, P = x_geometric.shape
    out = np.empty((A, P))
    for r in range(A):
        for c in range(P):
            out[r, c] = x_geometric[r, c] + 0.0
        if gradient_on[r]:
            for j in range(NJ):
                ex = (link[r, j] - motor[r]) * alpha[r]
                out[r, 5 * j + 2] = x_geometric[r, 5 * j + 2] + a[r, j] * ex
                out[r, 5 * j + 1] = x_geometric[r, 5 * j + 1] + d[r, j] * ex
            ex = (link[r, NJ] - motor[r]) * alpha[r]
            for i in range(3):
                out[r, 36 + i] = x_geometric[r, 36 + i] + tool[r, i] * ex
        for j in range(NJ):
            out[r, 5 * j] += drift[r, j]
    return out


@nb.njit(**JIT)
def step_twin_geometry(
    motor, motor_target, motor_decay, link, link_target, link_decay, wear_on, drift, normals,
    wear_sigma, root, band, growth_step, x_geometric, gradient_on, alpha, a, d, tool,
    thermal_on, ambient,
):  # fmt: skip
    """One iteration of the truth and what the twin is built from, in one call: step_state,
    then twin_parameters (A, 39) and ThermalExpansion.length_scale (A,) at ambient, as
    TruthStack.step, parameters_with_gradient and length_scale compute them."""
    step_state(motor, motor_target, motor_decay, link, link_target, link_decay, wear_on,
               drift, normals, wear_sigma, root, band, growth_step)  # fmt: skip
    x = twin_parameters(x_geometric, drift, gradient_on, link, motor, alpha, a, d, tool)
    scale = np.empty(motor.shape[0])
    for r in range(motor.shape[0]):
        scale[r] = 1.0 + alpha[r] * (ambient + motor[r]) if thermal_on[r] else 1.0
    return x, scale

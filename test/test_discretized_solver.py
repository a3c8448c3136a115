"""Internals of the exact solver of softarm_ros.models.discretized (paper 000) that make it fast.

References: the moment balance recomputed in the base frame from backbone points of an
independent forward kinematics; dense LAPACK solves of the Newton system; fresh (not
recycled) evaluations; one-by-one solves for the batch bookkeeping.
"""

import numpy as np
import pytest

from softarm_ros.models.discretized import PlanarArm


def two_segment_arm():
    return PlanarArm.from_yaml('two_segment_arm')


def off_equilibrium_state(arm, pressures, force):
    """Angles near, not at, the loaded equilibrium, with the solver's inputs for them."""
    p = np.atleast_2d(pressures)
    fc = np.array([[force[0] + 1j * force[1]]] * p.shape[0])
    m_p = arm._flex_moments(p)
    theta = np.array([arm.solve(row, force).angles[arm._layout['flex_index']] for row in p])
    theta *= np.linspace(0.8, 1.1, theta.shape[1])
    return theta, m_p, fc


@pytest.mark.parametrize('force', [(0.05, -0.294), (-0.2, 0.1), (0.0, 0.0)])
def test_load_frame_residual_matches_base_frame_moment_balance(force):
    """Truth: the residual rho_k = theta_k - (M_p + ((r_tip - c_k) x F)_z) / K recomputed in
    the base frame, with arc midpoints c_k found from the backbone points of the independent
    forward kinematics (PlanarArm._points, used by method='paper'): on the chord bisector, a
    sagitta away from the centre of curvature. Covers the rigid interface link."""
    arm = two_segment_arm()
    lay = arm._layout
    theta, m_p, fc = off_equilibrium_state(arm, [30e3, -12e3], force)
    rho = arm._equilibrium(theta, m_p, fc)['rho'][0]
    full = np.zeros(arm.n_elements)
    full[lay['flex_index']] = theta[0]
    pts = arm._points(full[None])[0]
    a, b = pts[:-1][lay['flex_index']], pts[1:][lay['flex_index']]
    t, length = theta[0], lay['flex_length']
    chord = b - a
    normal = np.column_stack([-chord[:, 1], chord[:, 0]]) / np.hypot(*chord.T)[:, None]
    sagitta = length / t * (1 - np.cos(t / 2))
    mid = (a + b) / 2 - normal * sagitta[:, None]
    lever = pts[-1] - mid
    moment = m_p[0] + lever[:, 0] * force[1] - lever[:, 1] * force[0]
    np.testing.assert_allclose(rho, t - moment / lay['flex_stiffness'], rtol=0, atol=1e-12)


def test_recycled_evaluation_is_identical_to_a_fresh_one():
    """Truth: a fresh evaluation. Overwriting the arrays of a dead state (what the batch
    Newton does to avoid allocating) must give bit-identical residual, geometry and
    Jacobian."""
    arm = two_segment_arm()
    rng = np.random.default_rng(5)
    pressures = rng.uniform(-60e3, 60e3, size=(12, 2))
    theta, m_p, fc = off_equilibrium_state(arm, pressures, (0.05, -0.294))
    ctx = arm._context(m_p, fc)
    fresh = arm._jacobian_parts(arm._equilibrium(theta, m_p, fc, ctx))
    dead = arm._jacobian_parts(arm._equilibrium(0.5 * theta[::-1].copy(), m_p, fc, ctx))
    recycled = arm._jacobian_parts(arm._equilibrium(theta, m_p, fc, ctx, out=dead))
    for key in ('rho', 'turn', 'second', 'chord', 'link', 'ends', 'lever', 'lower', 'upper',
                'diag'):
        np.testing.assert_array_equal(recycled[key], fresh[key], err_msg=key)
    assert recycled['rho'] is dead['rho']  # really overwritten, not reallocated


@pytest.mark.parametrize('rows', [1, 3, 16])
def test_newton_step_agrees_with_dense_lapack(rows):
    """Truth: numpy.linalg.solve of the dense Jacobian. One row uses Sherman-Morrison with
    two BLAS triangular solves, a few rows LAPACK, larger batches the O(n) sweep."""
    arm = two_segment_arm()
    rng = np.random.default_rng(rows)
    pressures = rng.uniform(-60e3, 60e3, size=(rows, 2))
    theta, m_p, fc = off_equilibrium_state(arm, pressures, (-0.1, -0.3))
    eq = arm._jacobian_parts(arm._equilibrium(theta, m_p, fc))
    rhs = rng.normal(size=theta.shape)
    expected = np.linalg.solve(arm._dense_jacobian(eq), rhs[:, :, None])[:, :, 0]
    np.testing.assert_allclose(arm._newton_step(eq, rhs), expected, rtol=1e-9, atol=1e-12)


def test_batch_bookkeeping_equals_single_solves():
    """Truth: each row solved alone (single-row path: no active set, no recycling). The
    batch mixes rows converged at the start (no load), ordinary rows, rows that need the
    line search and rows that need continuation (0.5 N on strongly bent arms), so that the
    active set starts as a subset, is compacted, and rows are re-evaluated on their own."""
    arm = two_segment_arm()
    rng = np.random.default_rng(11)
    pressures = np.vstack([rng.uniform(-60e3, 60e3, size=(18, 2)),
                           [[55716.0, -4959.0], [48393.0, 40008.0], [56974.0, -16208.0]],
                           rng.uniform(-60e3, 60e3, size=(3, 2))])
    forces = np.tile([0.0, -0.294], (pressures.shape[0], 1))
    forces[18:21] = [0.0, -0.5]
    forces[21:] = 0.0
    forces[:6] = rng.normal(0.0, 0.2, size=(6, 2))
    batch = arm.solve_many(pressures, forces)
    assert batch.success.all()
    for k in range(len(batch)):
        single = arm.solve(pressures[k], forces[k])
        assert single.success
        np.testing.assert_allclose(batch.tip[k], single.tip, rtol=0, atol=1e-11)
        np.testing.assert_allclose(batch.points[k], single.points, rtol=0, atol=1e-11)
        assert batch.residual[k] <= arm.tolerance

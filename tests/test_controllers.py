import numpy as np
from hypothesis import given, settings, strategies as st

from omr_rt.control import numpy_oracle as reference
from omr_rt.config import ControllerConfig, RobotConfig
from omr_rt.control.controllers import BoundedVelocity, ComputedTorque, make_controller
from omr_rt.control.model import RobotModel
from omr_rt.control.trajectories import Reference

ROBOT = RobotConfig()
MODEL = RobotModel.from_config(ROBOT)
CFG = ControllerConfig()
KP, KD = CFG.gains
num = st.floats(-3.0, 3.0, allow_nan=False)
vec3 = st.tuples(num, num, num)


def test_gains_from_omega_n_and_xi():
    assert KP == (25.0, 25.0, 25.0)
    assert np.allclose(KD, (8.5, 8.5, 8.5))


@settings(max_examples=300)
@given(vec3, vec3, vec3, vec3, vec3)
def test_bv_matches_numpy_transcription(q, qdot, qd, vd, ad):
    ref = Reference(qd, vd, ad)
    out = BoundedVelocity.from_config(MODEL, CFG).update(q, qdot, ref)
    tau, tau_ct, tau_lv = reference.bounded_velocity(
        ROBOT, KP, KD, CFG.lower_bounds, CFG.upper_bounds, CFG.delta, CFG.lambda_, q, qdot, qd, vd, ad)
    assert np.allclose(out.tau, tau, rtol=1e-9, atol=1e-9)
    assert np.allclose(out.tau_ct, tau_ct, rtol=1e-9, atol=1e-9)
    assert np.allclose(out.tau_lv, tau_lv, rtol=1e-9, atol=1e-9)


@given(vec3, vec3, vec3, vec3, vec3)
def test_ct_closed_loop_is_eq9(q, qdot, qd, vd, ad):
    """With the nominal plant, qddot_err + kD e_dot + kP e = 0."""
    out = ComputedTorque.from_config(MODEL, CFG).update(q, qdot, Reference(qd, vd, ad))
    acc = MODEL.forward_dynamics(q, qdot, out.tau)
    for i in range(3):
        residual = (acc[i] - ad[i]) + KD[i] * (qdot[i] - vd[i]) + KP[i] * (q[i] - qd[i])
        assert abs(residual) < 1e-8


@given(vec3, vec3, vec3, vec3, vec3)
def test_bv_closed_loop_is_eq23(q, qdot, qd, vd, ad):
    """qddot_err + kD e_dot + kP e - A F(qdot) = 0, and a_i = lambda_i + |z_i| > 0."""
    out = BoundedVelocity.from_config(MODEL, CFG).update(q, qdot, Reference(qd, vd, ad))
    acc = MODEL.forward_dynamics(q, qdot, out.tau)
    for i in range(3):
        z = ad[i] - KD[i] * (qdot[i] - vd[i]) - KP[i] * (q[i] - qd[i])
        assert abs(out.a[i] - (CFG.lambda_[i] + abs(z))) < 1e-12
        assert abs(acc[i] - z - out.a[i] * out.f[i]) < 1e-8


def test_bv_equals_ct_inside_dead_zone():
    ref = Reference((1.0, 0.5, 0.2), (0.05, -0.05, 0.1), (0.0, 0.0, 0.0))
    q, qdot = (0.9, 0.4, 0.1), (0.1, 0.0, 0.05)
    bv = make_controller("bv", MODEL, CFG).update(q, qdot, ref)
    ct = make_controller("ct", MODEL, CFG).update(q, qdot, ref)
    assert bv.f == (0.0, 0.0, 0.0)
    assert bv.tau == ct.tau


def test_bv_decelerates_above_the_bound():
    """Above the upper bound f = -1, so qddot_i = z_i - a_i <= -lambda_i (eq. 39)."""
    ref = Reference((5.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    q, qdot = (0.0, 0.0, 0.0), (0.4, 0.0, 0.0)  # far behind and too fast
    out = make_controller("bv", MODEL, CFG).update(q, qdot, ref)
    acc = MODEL.forward_dynamics(q, qdot, out.tau)
    assert out.f[0] == -1.0
    assert acc[0] <= -CFG.lambda_[0] + 1e-9

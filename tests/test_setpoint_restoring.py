"""Pressed `balanced`, `restoring` and `restoring_sampled` FCM–ML set points (issue 7), checked through MuJoCo's
own forward pass."""

import jax
import numpy as np
import pytest

from musclerl.analysis.diagnosis import reflex_torque
from musclerl.feedback import make_fcm
from musclerl.limbs import load_limb
from musclerl.presets import PRESETS
from musclerl.setpoint import bound_press, static_setpoints
from musclerl.setpoint_restoring import restoring_setpoints

A0 = float(jax.nn.sigmoid(4.0))


@pytest.fixture(scope="module")
def arm():
    return load_limb("right_arm")


def _fcm(limb):
    v = PRESETS["improved"]
    return make_fcm("ml", limb.n_muscles, limb.n_joints, ml_variant=v.ml_variant, ml_gain=v.ml_gain,
                    ml_offset=v.ml_offset, ml_rate=v.ml_rate)


def _paper_q(limb, code, deg):
    paper = np.asarray(limb.table.target, np.float64).copy()
    paper[limb.codes.index(code)] = deg
    return np.asarray(limb.paper_to_qpos(paper), np.float64)[limb.free_qadr]


def test_bound_press_finds_the_targets_on_a_range_bound(arm):
    press = bound_press(arm, 0.3)
    assert press[arm.codes.index("ELW")] == pytest.approx(0.3)  # full pronation: pro_sup's upper bound
    assert np.count_nonzero(press) == 1
    assert np.count_nonzero(bound_press(load_limb("right_leg"), 0.3)) == 0


def test_pressed_balance_holds_the_press_through_mujoco(arm):
    fcm = _fcm(arm)
    l0 = static_setpoints(arm, fcm, A0, balanced=True, press=0.5)
    net, _ = reflex_torque(arm, l0, fcm, A0, arm.target_qpos[arm.free_qadr])
    np.testing.assert_allclose(net, bound_press(arm, 0.5), atol=0.05)


def test_restoring_setpoints_restore_elw_over_its_range(arm):
    fcm = _fcm(arm)
    l0, info = restoring_setpoints(arm, fcm, A0, return_info=True)
    assert info["joints"] == ["ELW"]
    # at the NBP: pressed into the bound by PRESS, every other DoF balanced (MuJoCo forward pass, not the solver's map)
    net, _ = reflex_torque(arm, l0, fcm, A0, arm.target_qpos[arm.free_qadr])
    np.testing.assert_allclose(net, bound_press(arm, 0.3), atol=0.05)
    # along ELW the static torque points back to full pronation everywhere; the balanced rule's does not
    j = arm.codes.index("ELW")
    lbal = static_setpoints(arm, fcm, A0, balanced=True, press=0.3)
    for deg in (5.0, 20.0, 35.0, 45.0, 90.0, 170.0):
        tau = reflex_torque(arm, l0, fcm, A0, _paper_q(arm, "ELW", deg))[0][j]
        assert tau > 0.1, (deg, tau)
    assert min(reflex_torque(arm, lbal, fcm, A0, _paper_q(arm, "ELW", d))[0][j] for d in (30.0, 35.0, 40.0)) < 0
    assert min(info["margin_nm"]["restoring"]) > 0 > min(info["margin_nm"]["balanced"])


def test_restoring_is_balanced_where_no_target_sits_on_a_bound():
    leg = load_limb("right_leg")
    fcm = _fcm(leg)
    np.testing.assert_array_equal(restoring_setpoints(leg, fcm, A0), static_setpoints(leg, fcm, A0, balanced=True))


def test_restoring_refuses_a_gain_too_small_for_its_search_box(arm):
    weak = make_fcm("ml", arm.n_muscles, arm.n_joints, ml_variant="reflex", ml_gain=5.0, ml_offset=2.0)
    with pytest.raises(RuntimeError, match="too small"):
        restoring_setpoints(arm, weak, A0)


def test_restoring_sampled_restores_elw_at_postures_it_never_saw():
    # the sampled rule's rows draw the other joints with NumPy seed OTHERS_SEED; judge both rules at other postures
    # (another seed), through MuJoCo's forward pass: pronating torque with ELW 5…90° and the rest anywhere in range
    from musclerl.setpoint_restoring import N_OTHERS

    arm = load_limb("right_arm", "paper")
    fcm = _fcm(arm)
    plain = restoring_setpoints(arm, fcm, A0)
    l0, info = restoring_setpoints(arm, fcm, A0, others=N_OTHERS, return_info=True)
    assert len(info["angles"]) == (1 + N_OTHERS) * sum(info["on_line"])
    net, _ = reflex_torque(arm, l0, fcm, A0, arm.target_qpos[arm.free_qadr])
    np.testing.assert_allclose(net, bound_press(arm, 0.3), atol=0.05)  # the NBP equality still holds
    rng = np.random.default_rng(12345)
    lo, hi = arm.table.sample_range.T
    j = arm.codes.index("ELW")
    tau = {"plain": [], "sampled": []}
    for _ in range(40):
        x = rng.uniform(lo, hi)
        x[j] = rng.uniform(5.0, 90.0)
        q = np.asarray(arm.paper_to_qpos(x), np.float64)[arm.free_qadr]
        for name, sp in (("plain", plain), ("sampled", l0)):
            tau[name].append(reflex_torque(arm, sp, fcm, A0, q)[0][j])
    frac = {k: float(np.mean(np.asarray(v) > 0)) for k, v in tau.items()}
    assert frac["sampled"] > max(0.6, frac["plain"] + 0.2), frac  # measured at gain 150: 0.72 against 0.33
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="others"):
            restoring_setpoints(arm, fcm, A0, others=bad)


def test_restoring_solve_gradients_match_finite_differences(monkeypatch):
    # the analytic gradients SLSQP gets (objective and the NBP balance's Jacobian), against central differences
    import scipy.optimize

    seen = {}
    real = scipy.optimize.minimize

    def spy(fun, x0, **kw):
        seen.update(fun=fun, x0=np.array(x0), cons=kw["constraints"][0])
        return real(fun, x0, **kw)

    monkeypatch.setattr(scipy.optimize, "minimize", spy)
    arm = load_limb("right_arm", "paper")
    restoring_setpoints(arm, _fcm(arm), A0, others=2)
    rng = np.random.default_rng(0)
    for d in (seen["x0"], seen["x0"] + rng.uniform(-0.01, 0.01, seen["x0"].shape)):
        h = 1e-6
        eye = np.eye(len(d))
        f, g = seen["fun"](d)
        fd = np.array([(seen["fun"](d + h * e)[0] - seen["fun"](d - h * e)[0]) / (2 * h) for e in eye])
        np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6 * max(1.0, np.abs(fd).max()))
        jac = seen["cons"]["jac"](d)
        fdj = np.stack([(seen["cons"]["fun"](d + h * e) - seen["cons"]["fun"](d - h * e)) / (2 * h) for e in eye], 1)
        np.testing.assert_allclose(jac, fdj, rtol=1e-4, atol=1e-7)

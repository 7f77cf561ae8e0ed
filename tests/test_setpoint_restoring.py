"""Pressed `balanced` and `restoring` FCM–ML set points (issue 7), checked through MuJoCo's own forward pass."""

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

"""Limb loading: counts, the paper <-> model convention, l0 at the NBP, moment-arm signs, bad input."""

import mujoco
import numpy as np
import pytest

from musclerl.limbs import LimbConfigError, load_limb, load_table, model_to_paper_deg, muscle_lengths
from musclerl.limbs.convention import TABLE_FILE, shoulder_model_to_paper, shoulder_paper_to_model


@pytest.fixture(scope="module")
def arm():
    return load_limb("right_arm", "all")


@pytest.fixture(scope="module")
def leg():
    return load_limb("right_leg", "all")


def test_counts(arm, leg):
    assert arm.codes == ("ELV", "ELW", "SHU", "SHV", "SHW")
    assert leg.codes == ("KNV", "KNW", "HPU", "HPV", "HPW")
    # five free joints + MoBL-ARMS shoulder1_r2 counter-rotation; knee: + 6 coupled joints.
    assert (arm.model.nq, leg.model.nq) == (6, 11)
    assert (arm.n_muscles, leg.n_muscles) == (47, 31)
    assert load_limb("right_arm", "paper").n_muscles == 20
    assert load_limb("right_leg", "paper").n_muscles == 31
    assert arm.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert arm.model.nmesh == 0 and arm.render_model.nmesh > 0
    assert arm.render_model.nq == arm.model.nq


@pytest.mark.parametrize("limb", ["right_arm", "right_leg"])
def test_round_trip(limb):
    lb = load_limb(limb, "all")
    rng = np.random.default_rng(1)
    p = rng.uniform(lb.table.sample_range[:, 0], lb.table.sample_range[:, 1], size=(200, 5))
    qpos = np.asarray(lb.paper_to_qpos(p))
    model_deg = np.rad2deg(qpos[:, lb.free_qadr])
    inside = np.all((model_deg > lb.model_range_deg[:, 0] + 1e-3) & (model_deg < lb.model_range_deg[:, 1] - 1e-3), 1)
    assert inside.mean() > 0.4
    back = np.asarray(model_to_paper_deg(lb.table, model_deg))
    np.testing.assert_allclose(back[inside], p[inside], atol=2e-3)


def test_shoulder_conversion_by_hand():
    # 90 deg flexion, no abduction: plane of elevation 90 (sagittal), elevation 90.
    phi, beta = shoulder_paper_to_model(-90.0, 0.0)
    np.testing.assert_allclose([phi, beta], [90.0, 90.0], atol=1e-3)
    # pure abduction 60: frontal plane (phi 0), elevation 60.
    np.testing.assert_allclose(shoulder_paper_to_model(0.0, 60.0), [0.0, 60.0], atol=1e-3)
    # the NBP: flexion 36 then abduction 36 -> beta = acos(cos36 cos36), phi = atan2(cos36 sin36, sin36).
    c, s = np.cos(np.deg2rad(36)), np.sin(np.deg2rad(36))
    np.testing.assert_allclose(
        shoulder_paper_to_model(-36.0, 36.0), np.rad2deg([np.arctan2(c * s, s), np.arccos(c * c)]), atol=1e-3
    )
    np.testing.assert_allclose(shoulder_model_to_paper(*shoulder_paper_to_model(-36.0, 36.0)), [-36, 36], atol=1e-3)


def test_l0_reproduces_nbp_lengths(arm):
    # Independent route to the NBP: model joint angles typed from the table's conversion by hand.
    d = mujoco.MjData(arm.model)
    c, s = np.cos(np.deg2rad(36)), np.sin(np.deg2rad(36))
    phi, beta = np.arctan2(c * s, s), np.arccos(c * c)
    for name, val in [("elbow_flexion_r", np.deg2rad(88)), ("pro_sup_r", np.deg2rad(90)),
                      ("shoulder_rot_r", np.deg2rad(-39)), ("elv_angle_r", phi), ("shoulder_elv_r", beta),
                      ("shoulder1_r2_r", -phi)]:
        d.qpos[arm.model.joint(name).qposadr[0]] = val
    mujoco.mj_forward(arm.model, d)
    np.testing.assert_allclose(d.actuator_length, arm.l0, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(muscle_lengths(arm.model, arm.target_qpos), arm.l0)


def _moment_arm(lb, code, muscle, h=1.0):
    """-dl/dθ (cm/rad) in the paper's convention at the NBP (forearm at mid-range), central differences."""
    j = lb.codes.index(code)
    at = lb.table.target.copy()
    if "ELW" in lb.codes:
        at[lb.codes.index("ELW")] = 90.0  # the NBP's ELW sits at the pronation limit
    lo, hi = at.copy(), at.copy()
    lo[j] -= h
    hi[j] += h
    dl = muscle_lengths(lb.model, np.asarray(lb.paper_to_qpos(hi))) - muscle_lengths(
        lb.model, np.asarray(lb.paper_to_qpos(lo))
    )
    return -dl[lb.muscles.index(muscle)] / np.deg2rad(2 * h) * 100


@pytest.mark.parametrize(
    "limb,code,muscle,sign",
    [
        ("right_arm", "ELV", "BRA", -1), ("right_arm", "ELV", "TRIlong", 1),  # flexion negative
        ("right_arm", "ELW", "PT", -1), ("right_arm", "ELW", "SUP", 1),  # pronators negative
        ("right_arm", "SHU", "SUBSC", 1), ("right_arm", "SHU", "INFSP", -1),  # internal rotation positive
        ("right_arm", "SHV", "DELT1", -1), ("right_arm", "SHV", "DELT3", 1),
        ("right_arm", "SHW", "DELT2", 1), ("right_arm", "SHW", "PECM1", -1),  # abduction positive
        ("right_leg", "KNV", "bfsh_r", 1), ("right_leg", "KNV", "vaslat_r", -1),  # knee flexion positive
        ("right_leg", "HPU", "tfl_r", 1), ("right_leg", "HPU", "glmax1_r", -1),
        ("right_leg", "HPV", "iliacus_r", -1), ("right_leg", "HPV", "glmax2_r", 1),
        ("right_leg", "HPW", "glmed2_r", 1), ("right_leg", "HPW", "addlong_r", -1),
    ],
)
def test_moment_arm_signs_match_paper_convention(limb, code, muscle, sign):
    assert np.sign(_moment_arm(load_limb(limb, "all"), code, muscle)) == sign


def test_bad_names():
    with pytest.raises(LimbConfigError, match="right_elbow"):
        load_limb("right_elbow")
    with pytest.raises(LimbConfigError, match="some"):
        load_limb("right_arm", "some")
    with pytest.raises(LimbConfigError, match="NOTAMUSCLE"):
        load_limb("right_arm", muscle_names=("BRA", "NOTAMUSCLE"))
    with pytest.raises(LimbConfigError, match="FDS5|EDM"):
        load_limb("right_leg", muscle_names=("FDS5",))
    with pytest.raises(LimbConfigError, match="crosses none"):
        load_limb("right_leg", muscle_names=("soleus_r",))
    with pytest.raises(LimbConfigError, match="XYZ"):
        load_table("right_arm").index("XYZ")


def test_target_outside_model_range(tmp_path):
    text = TABLE_FILE.read_text().replace("target = -88.0", "target = 20.0")
    bad = tmp_path / "table.toml"
    bad.write_text(text)
    with pytest.raises(LimbConfigError, match="ELV"):
        load_limb("right_arm", "all", table_path=str(bad))


def test_out_of_range_posture(arm):
    with pytest.raises(LimbConfigError, match="ELV"):
        arm.check_paper_angles([-170.0, 0, 0, 0, 0])
    with pytest.raises(LimbConfigError, match="SHW"):
        arm.check_paper_angles([-88.0, 0, 0, 0, np.nan])
    with pytest.raises(LimbConfigError, match="needs 5"):
        arm.check_paper_angles([0.0, 0.0])

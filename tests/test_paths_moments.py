"""Sweep API (lengths, analytic moment arms) and the muscle-path continuity check."""

import mujoco
import numpy as np
import pytest

from musclerl.limbs import LimbConfigError, load_limb
from musclerl.limbs.moments import evaluate_path, joint_sweep, model_joint_sweep, model_range_paper_deg, moment_arms
from musclerl.limbs.paths import find_discontinuities

H_DEG = 0.01  # central-difference step (degrees)
# Tolerance on |analytic − central difference| in cm/rad. Truncation error of the central difference is
# h²/6·|l'''| ≈ 5e-9 cm/rad for |l'''| ~ 1 m/rad³ at h = 0.01°; float64 round-off is ε·l/h ≈ 1e-10 cm/rad.
# 1e-4 cm/rad leaves four orders of margin yet is 1e-4 of a typical moment arm (1–9 cm), so a wrong sign,
# a missing coupling term (knee) or a wrong convention Jacobian (shoulder) would fail by orders of magnitude.
TOL_CM = 1e-4


@pytest.mark.parametrize("limb_name", ["right_arm", "right_leg"])
def test_moment_arm_is_minus_dl_dtheta(limb_name):
    limb = load_limb(limb_name, "all")
    rng = np.random.default_rng(3)
    at = limb.table.target.copy()
    if "ELW" in limb.codes:
        at[limb.codes.index("ELW")] = 90.0  # mid-range forearm: the NBP sits at the pronation limit
    for code in limb.codes:
        j = limb.codes.index(code)
        angles = at[j] + rng.uniform(-8, 8, size=6)
        if limb.table.kind[j] == "linear":
            lo, hi = model_range_paper_deg(limb, code)
            angles = np.clip(angles, lo + 2 * H_DEG, hi - 2 * H_DEG)
        s = joint_sweep(limb, code, angles, at)
        plus, minus = joint_sweep(limb, code, angles + H_DEG, at), joint_sweep(limb, code, angles - H_DEG, at)
        fd = -(plus.length_m - minus.length_m) / np.deg2rad(2 * H_DEG) * 100.0
        np.testing.assert_allclose(s.moment_arm_cm, fd, atol=TOL_CM, err_msg=code)
        assert np.abs(s.moment_arm_cm).max() > 0.5  # the comparison is not between zeros


def test_sweep_agrees_with_posture_moment_arms_and_lengths():
    arm = load_limb("right_arm", "all")
    at = arm.table.target.copy()
    at[1] = 90.0
    r = moment_arms(arm, at, h_deg=0.05)
    for j, code in enumerate(arm.codes):
        s = joint_sweep(arm, code, [at[j]], at)
        np.testing.assert_allclose(s.moment_arm_cm[0], r[:, j], atol=2e-3)
    s = joint_sweep(arm, "ELV", [arm.table.target[0]])
    np.testing.assert_allclose(s.length_m[0], arm.l0, atol=1e-12)
    # model-convention sweep: ELV = −elbow_flexion, so r_model = −r_paper at the same posture
    m = model_joint_sweep(arm, 0, [-at[0]], np.rad2deg(np.asarray(arm.paper_to_qpos(at))[arm.free_qadr]))
    np.testing.assert_allclose(m.moment_arm_cm[0], -joint_sweep(arm, "ELV", [at[0]], at).moment_arm_cm[0], atol=1e-9)


def test_sweep_bad_input():
    arm = load_limb("right_arm", "paper")
    with pytest.raises(LimbConfigError, match="ELV.*outside its model range"):
        joint_sweep(arm, "ELV", [-100.0, 20.0])
    with pytest.raises(LimbConfigError, match="XYZ"):
        joint_sweep(arm, "XYZ", [0.0])
    with pytest.raises(LimbConfigError, match="outside"):
        joint_sweep(arm, "ELV", [np.nan])
    with pytest.raises(LimbConfigError, match="not a linear"):
        model_range_paper_deg(arm, "SHV")


def _wrap_model(lo_deg: float, hi_deg: float) -> mujoco.MjModel:
    """A tendon from a fixed site around a cylinder (no side site) to a site on a hinged arm. Turning the
    hinge sweeps the insertion across the cylinder; at −90° it crosses into the cylinder, where MuJoCo
    turns the wrap off and the length drops by about the wrapped arc (≈3 cm)."""
    return mujoco.MjModel.from_xml_string(f"""
<mujoco>
  <worldbody>
    <site name="origin" pos="-0.3 0 0"/>
    <geom name="cyl" type="cylinder" size="0.05 0.1"/>
    <body name="arm" pos="0.05 0.5 0">
      <joint name="hinge" type="hinge" axis="0 0 1" range="{lo_deg} {hi_deg}"/>
      <geom type="sphere" size="0.01" pos="0 -0.5 0" mass="0.1"/>
      <site name="insertion" pos="0.5 0 0"/>
    </body>
  </worldbody>
  <tendon><spatial name="t"><site site="origin"/><geom geom="cyl"/><site site="insertion"/></spatial></tendon>
  <actuator><muscle name="m" tendon="t"/></actuator>
</mujoco>""")


def _check(model, lo_deg, hi_deg):
    grid = np.deg2rad(np.arange(lo_deg, hi_deg + 1e-9, 0.25))
    lengths, derivs = evaluate_path(model, grid[:, None], np.ones((len(grid), 1)))

    def evaluate(theta):
        l, g = evaluate_path(model, np.array([[theta]]), np.ones((1, 1)))
        return l[0], g[0]

    return find_discontinuities(lengths, derivs, grid, evaluate), lengths


def test_path_check_finds_the_jump():
    found, _ = _check(_wrap_model(-110, -60), -110, -60)
    assert len(found) == 1
    m, kind, theta, size_mm = found[0]
    assert (m, kind) == (0, "jump")
    assert np.rad2deg(theta) == pytest.approx(-90.0, abs=1e-3)
    # independent size: with the insertion at (0.05, 0) on the cylinder, wrapped length = tangent (√(0.3²−0.05²))
    # + arc 0.05·(π/2 + asin(0.05/0.3)); straight (insertion inside, wrap off) = 0.35. Below −90° the insertion
    # is inside, so the length rises by (wrapped − straight) as the angle increases through −90°.
    wrapped = np.sqrt(0.3**2 - 0.05**2) + 0.05 * (np.pi / 2 + np.arcsin(0.05 / 0.3))
    assert size_mm == pytest.approx((wrapped - 0.35) * 1e3, rel=1e-3)


def test_path_check_finds_none_in_a_smooth_sweep():
    found, lengths = _check(_wrap_model(-88, -30), -88, -30)
    assert found == []
    assert np.ptp(lengths) > 0.01  # the sweep includes the onset of wrapping, not a constant path


def test_reference_data_load_and_convert(tmp_path):
    from musclerl.limbs.refdata import load_all, load_dataset
    from musclerl.limbs.validation import compare

    sets = {d.name: d for d in load_all()}
    murray = sets["murray1995_fig4_male_specimen"]
    ang, cm = murray.curves["BRA"]
    assert murray.joint == "ELV" and ang[0] == -115.0 and cm[0] == pytest.approx(-3.286)  # flexion -> negative
    comps = compare(load_limb("right_arm", "all"), murray)
    assert [c.muscle for c in comps] == ["BRA"] and np.all(comps[0].model_cm < 0)  # the model's BRA flexes too
    bad = tmp_path / "bad.csv"
    bad.write_text("# citation: x\nmuscle,source_deg,source_cm\nBRA,1,2\n")
    with pytest.raises(LimbConfigError, match="bad.csv.*obtained"):
        load_dataset(bad)


def test_biceps_on_the_elbow_cylinder_stays_a_flexor_at_full_extension():
    """With the forearm pronated (the NBP) myo-sim's biceps turns extending near full extension, and at the data's
    forearm posture (ELW 90) it is ≈ 0 where Pigeon et al. (1996) give −1.7 cm/rad at ELV −5 (flexing).
    ``biceps_path="elbow_cylinder"`` keeps both heads flexing there, moves towards the data and changes nothing
    else: no other muscle's path, no muscle parameter, no tendon property."""
    from musclerl.limbs.refdata import DATA_DIR, load_dataset

    shipped, fixed = load_limb("right_arm", "paper"), load_limb("right_arm", "paper", biceps_path="elbow_cylinder")
    assert (shipped.biceps_path, fixed.biceps_path) == ("myo-sim", "elbow_cylinder")
    elv = [-88.0, -60.0, -5.0, 0.0]
    heads = [shipped.muscles.index(m) for m in ("BIClong", "BICshort")]
    a = joint_sweep(shipped, "ELV", elv).moment_arm_cm[:, heads]
    b = joint_sweep(fixed, "ELV", elv).moment_arm_cm[:, heads]
    assert (a[2:] > 0.4).all() and (b[2:] < -0.6).all()  # paper convention: − flexes the elbow
    np.testing.assert_allclose(b[:2], a[:2], atol=1e-9)
    at90 = np.asarray(shipped.table.target, np.float64).copy()
    at90[shipped.codes.index("ELW")] = 90.0
    angles, data = load_dataset(DATA_DIR / "pigeon1996_elbow_regressions.csv").curves["BIC"]
    ref = np.interp(-5.0, angles, data)
    a90 = joint_sweep(shipped, "ELV", [-5.0], at90).moment_arm_cm[0, heads]
    b90 = joint_sweep(fixed, "ELV", [-5.0], at90).moment_arm_cm[0, heads]
    assert ref < -1.5 and (np.abs(b90 - ref) < np.abs(a90 - ref)).all() and (b90 < 0).all()
    others = [i for i in range(shipped.n_muscles) if i not in heads]
    np.testing.assert_allclose(joint_sweep(fixed, "ELV", elv).moment_arm_cm[:, others],
                               joint_sweep(shipped, "ELV", elv).moment_arm_cm[:, others], atol=1e-9)
    for f in ("actuator_gainprm", "actuator_biasprm", "actuator_lengthrange", "body_mass"):
        np.testing.assert_array_equal(getattr(fixed.model, f), getattr(shipped.model, f))
    ms, mf = shipped.model, fixed.model
    names = [ms.tendon(i).name for i in range(ms.ntendon)]
    for f in ("tendon_stiffness", "tendon_damping", "tendon_frictionloss", "tendon_armature", "tendon_limited",
              "tendon_range", "tendon_margin", "tendon_solref_lim", "tendon_solimp_lim", "tendon_width"):
        np.testing.assert_array_equal([getattr(mf, f)[mf.tendon(n).id] for n in names],
                                      [getattr(ms, f)[ms.tendon(n).id] for n in names], err_msg=f)
    leg = load_limb("right_leg", "paper", biceps_path="elbow_cylinder")  # no biceps: the same model
    np.testing.assert_array_equal(leg.l0, load_limb("right_leg", "paper").l0)
    assert leg.biceps_path == "myo-sim"
    with pytest.raises(LimbConfigError, match="unknown biceps_path 'straight'"):
        load_limb("right_arm", "paper", biceps_path="straight")

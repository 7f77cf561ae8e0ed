"""Feedback control models: formulas by hand, vmap over kinds, Appendix A table and mapping."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from musclerl import feedback as fb

ARM_JOINTS = ("ELV", "ELW", "SHU", "SHV", "SHW")
LEG_JOINTS = ("KNV", "KNW", "HPU", "HPV", "HPW")
ARM = ("DELT1 DELT2 DELT3 SUPSP INFSP SUBSC TMIN TMAJ PECM1 PECM2 PECM3 LAT1 LAT2 LAT3 CORB TRIlong TRIlat "
       "TRImed ANC SUP BIClong BICshort BRA BRD ECRL ECRB ECU FCR FCU PL PT PQ").split()
LEG = ("addbrev_r addlong_r addmagDist_r addmagIsch_r addmagMid_r addmagProx_r bflh_r bfsh_r edl_r ehl_r "
       "fdl_r fhl_r gaslat_r gasmed_r glmax1_r glmax2_r glmax3_r glmed1_r glmed2_r glmed3_r glmin1_r "
       "glmin2_r glmin3_r grac_r iliacus_r perbrev_r perlong_r piri_r psoas_r recfem_r sart_r semimem_r "
       "semiten_r soleus_r tfl_r tibant_r tibpost_r vasint_r vaslat_r vasmed_r").split()

DTH = np.array([[10.0, -5.0, 0.0, 20.0, -8.0], [-3.0, 1.0, 4.0, 0.0, 2.0]])
DL = np.array([[0.0, 0.01, -0.02], [0.005, 0.03, -0.001]])
COEF = np.array([[0.5, 0.0, 0.0, -0.2, 0.0], [0.0, -0.5, 0.2, 0.0, 0.5], [0.0] * 5], np.float32)


def sig(x):
    return 1.0 / (1.0 + np.exp(-x))


def test_u_max_by_hand():
    none = fb.make_fcm("none", 3, 5)
    np.testing.assert_array_equal(np.asarray(fb.u_max(none, DTH, DL)), 1.0)
    ml = fb.make_fcm("ml", 3, 5)
    np.testing.assert_allclose(np.asarray(fb.u_max(ml, DTH, DL)), sig(-500 * DL + 5), rtol=1e-6)
    rf = fb.make_fcm("ml", 3, 5, ml_variant="reflex")
    np.testing.assert_allclose(np.asarray(fb.u_max(rf, DTH, DL)), sig(500 * DL - 5), rtol=1e-6)
    ja = fb.make_fcm("ja", 3, 5, ja_coef=COEF)
    np.testing.assert_allclose(np.asarray(fb.u_max(ja, DTH, DL)), sig(DTH @ COEF.T), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(fb.u_max(ja, DTH, DL))[:, 2], 0.5)  # zero row → sig(0)
    jn = fb.make_fcm("ja", 3, 5, ja_coef=COEF, ja_sign=-1.0)
    np.testing.assert_allclose(np.asarray(fb.u_max(jn, DTH, DL)), sig(-DTH @ COEF.T), rtol=1e-6)


def test_printed_and_reflex_are_mirror_images():
    dl = 0.01 + np.linspace(-0.05, 0.05, 41)[:, None]  # centred on Δl = offset/gain
    p = np.asarray(fb.u_max(fb.make_fcm("ml", 1, 5), np.zeros((41, 5)), dl))
    r = np.asarray(fb.u_max(fb.make_fcm("ml", 1, 5, ml_variant="reflex"), np.zeros((41, 5)), dl))
    np.testing.assert_allclose(p, 1.0 - r, rtol=1e-5, atol=1e-7)  # sig(x) = 1 − sig(−x)
    np.testing.assert_allclose(p, r[::-1], rtol=1e-5, atol=1e-7)  # mirrored about Δl = 0.01
    assert p[0, 0] > p[-1, 0] and r[0, 0] < r[-1, 0]


def test_vmap_over_stacked_kinds():
    ps = [fb.make_fcm("none", 3, 5), fb.make_fcm("ml", 3, 5), fb.make_fcm("ja", 3, 5, ja_coef=COEF)]
    out = jax.jit(jax.vmap(fb.u_max, in_axes=(0, None, None)))(fb.stack_fcms(*ps), jnp.asarray(DTH),
                                                                jnp.asarray(DL))
    assert out.shape == (3, 2, 3)
    for i, p in enumerate(ps):
        np.testing.assert_allclose(np.asarray(out[i]), np.asarray(fb.u_max(p, DTH, DL)), rtol=1e-6)


def test_appendix_a_table():
    arm, leg = fb.load_ja_table("right_arm"), fb.load_ja_table("right_leg")
    assert len(arm["muscle"]) == arm["equations"] == 20
    assert len(leg["muscle"]) == leg["equations"] == 29
    eqs = [m["eq"] for m in arm["muscle"] + leg["muscle"]]
    assert eqs == [f"A{i}" for i in range(1, 50)]
    for t in (arm, leg):
        for m in t["muscle"]:
            assert m["coef"] and set(m["coef"]) <= set(t["joints"])
            assert all(abs(v) in (0.2, 0.5) for v in m["coef"].values())
    by = {m["eq"]: m for m in arm["muscle"] + leg["muscle"]}
    assert by["A10"]["coef"] == {"SHV": -0.5, "SHW": -0.2, "ELV": -0.5, "ELW": 0.2}
    assert by["A5"]["name"] == "Teres minor" and by["A5"]["coef"] == {"SHW": -0.5}
    assert by["A40"]["coef"] == {"KNV": 0.2, "HPV": -0.2, "HPU": -0.2, "HPW": -0.2, "KNW": 0.2}
    assert by["A43"]["coef"] == {"HPV": -0.5, "HPU": -0.5, "HPW": 0.5, "KNW": -0.2}


def test_ja_matrix_arm():
    coef, rep = fb.ja_matrix("right_arm", ARM, ARM_JOINTS)
    assert coef.shape == (32, 5) and coef.dtype == np.float32
    bic = coef[ARM.index("BIClong")]
    np.testing.assert_allclose(bic, [-0.5, 0.2, 0.0, -0.5, -0.2])
    np.testing.assert_allclose(coef[ARM.index("TMIN")], [0, 0, 0, 0, -0.5])
    assert len(rep["matched"]) == 20 and not rep["ambiguous"] and not rep["paper_not_found"]
    assert set(rep["unmatched_model"]) == {"PECM1", "PECM2", "PECM3", "LAT1", "LAT2", "LAT3", "ECRL", "ECRB",
                                           "ECU", "FCR", "FCU", "PL"}
    np.testing.assert_array_equal(coef[ARM.index("LAT1")], 0.0)


def test_ja_matrix_leg():
    coef, rep = fb.ja_matrix("right_leg", LEG, LEG_JOINTS)
    assert coef.shape == (40, 5)
    for n in ("glmax1_r", "glmax2_r", "glmax3_r"):
        np.testing.assert_allclose(coef[LEG.index(n)], [0, 0, 0, 0.5, 0])
    for n in ("addmagDist_r", "addmagIsch_r", "addmagMid_r", "addmagProx_r"):
        np.testing.assert_allclose(coef[LEG.index(n)], [0, 0, 0.5, -0.2, 0])
    absent = {e.split(" ", 1)[1] for e in rep["paper_absent_in_model"]}
    assert absent == {"Inferior gemellus", "Obturator externus", "Obturator internus", "Superior gemellus",
                      "Quadratus femoris", "Pectineus", "Plantaris", "Popliteus"}
    assert set(rep["unmatched_model"]) == {"edl_r", "ehl_r", "fdl_r", "fhl_r", "perbrev_r", "perlong_r",
                                           "soleus_r", "tibant_r", "tibpost_r"}
    # a subset of joints drops columns and says so
    sub, rep2 = fb.ja_matrix("right_leg", ["sart_r"], ["KNV", "HPV"])
    np.testing.assert_allclose(sub, [[0.2, -0.2]])
    assert "A40 Sartorius" in rep2["dropped_joints"]


def test_errors_name_the_bad_value():
    with pytest.raises(ValueError, match="'pid'"):
        fb.make_fcm("pid", 3, 5)
    with pytest.raises(ValueError, match="'inverted'"):
        fb.make_fcm("ml", 3, 5, ml_variant="inverted")
    with pytest.raises(ValueError, match="ja_coef"):
        fb.make_fcm("ja", 3, 5)
    with pytest.raises(ValueError, match="shape"):
        fb.make_fcm("ja", 3, 5, ja_coef=np.zeros((2, 5)))
    with pytest.raises(ValueError, match="'left_arm'"):
        fb.load_ja_table("left_arm")
    with pytest.raises(ValueError, match="'left_leg'"):
        fb.ja_matrix("left_leg", LEG, LEG_JOINTS)
    with pytest.raises(ValueError, match="XYZ"):
        fb.ja_matrix("right_arm", ARM, ["ELV", "XYZ"])

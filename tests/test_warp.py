"""MJX-Warp (``impl="warp"``) on Warp's CPU device against the native backend. Skipped without MuJoCo Warp
(the ``warp`` extra, which CI does not install); the first run compiles Warp's CPU kernels (~1.5 min)."""

import importlib.metadata as md

import jax.numpy as jnp
import numpy as np
import pytest
from rollouts import scan_rollout

from musclerl.limbs import load_limb
from musclerl.physics import make_backend, warp_available

pytestmark = pytest.mark.skipif(
    not warp_available(), reason="MuJoCo Warp is not installed (pip install 'musclerl[warp]'; CI skips it)"
)


def test_mujoco_warp_matches_mujoco_release():
    assert md.version("mujoco-warp") == md.version("mujoco")


@pytest.mark.parametrize("limb", ["right_arm", "right_leg"])
def test_warp_agrees_with_native(limb):
    """0.2 s from three postures, constant excitation U(0, 0.2): angles within 0.05 deg, lengths 1e-5 m.

    (Measured: 1e-4 deg arm, 9e-4 deg leg; both are float32 physics.)
    """
    lb = load_limb(limb, "paper")
    rng = np.random.default_rng(2)
    p = rng.uniform(lb.table.sample_range[:, 0], lb.table.sample_range[:, 1], size=(3, 5))
    q0 = np.asarray(lb.paper_to_qpos(p), np.float64)
    ctrl = jnp.asarray(np.random.default_rng(3).uniform(0, 0.2, (3, lb.n_muscles)), jnp.float32)
    be = make_backend(lb, "warp")
    assert be.name == "warp"
    qn, ln = scan_rollout(make_backend(lb, "native"), q0, ctrl, 20)
    qw, lw = scan_rollout(be, q0, ctrl, 20)
    err_deg = np.rad2deg(np.abs(np.asarray(qn) - np.asarray(qw))[..., lb.free_qadr])
    assert err_deg.max() < 0.05, err_deg.max(axis=(0, 1))
    assert np.abs(np.asarray(ln) - np.asarray(lw)).max() < 1e-5
    assert np.abs(np.asarray(qw)[-1] - q0).max() > 1e-3  # it moved

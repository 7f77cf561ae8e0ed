"""The physics integrator and substep as configuration (issue 2): limb loading, CLI, checkpoints, native."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from musclerl import checkpoint, cli
from musclerl.limbs import load_limb
from musclerl.physics import make_backend


def test_load_limb_sets_integrator_and_timestep():
    limb = load_limb("right_leg", "paper", timestep=0.002, integrator="rk4")
    assert limb.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert limb.model.opt.timestep == pytest.approx(0.002)
    default = load_limb("right_leg", "paper")
    assert default.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert default.model.opt.timestep == pytest.approx(0.005)
    assert load_limb("right_leg", "paper", integrator="implicitfast").model.opt.integrator == \
        mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_unknown_integrator_is_named():
    with pytest.raises(ValueError, match=r"unknown integrator 'midpoint'.*euler.*rk4.*implicitfast"):
        load_limb("right_leg", "paper", integrator="midpoint")
    with pytest.raises(ValueError, match="timestep"):
        load_limb("right_leg", "paper", timestep=-0.001)


@pytest.mark.parametrize("kw,needle", [({"integrator": "RK4"}, "--integrator: unknown value 'RK4'"),
                                       ({"timestep": 0.003}, "--timestep: physics timestep 0.003"),
                                       ({"timestep": 0.0}, "--timestep: must be > 0")])
def test_cli_refuses_bad_physics(kw, needle):
    with pytest.raises(ValueError) as e:
        cli.Args(**kw).validate()
    assert needle in str(e.value)


def test_old_checkpoint_config_restores_as_euler(tmp_path):
    """A config written before the fields existed is read as Euler at 0.005 s, and only as that."""
    old = cli.Args().run_config()
    assert old["integrator"] == "euler" and old["timestep"] == 0.005
    del old["integrator"], old["timestep"]
    checkpoint.save(tmp_path, 2, {"w": np.ones(3)}, {"t": np.zeros(2, np.int32)}, old)
    defaults = cli.Args().run_config()
    assert checkpoint.check_config(tmp_path, cli.Args().run_config(), defaults) == 2
    with pytest.raises(checkpoint.CheckpointError, match="differs in: integrator, timestep"):
        checkpoint.check_config(tmp_path, cli.Args(integrator="rk4", timestep=0.002).run_config(), defaults)


def _bare_angles(limb, q0, u, n_control, n_sub):
    """Independent reference: plain mj_step, state rounded to float32 per control step (as the graph holds it)."""
    m = limb.model
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    out = []
    for _ in range(n_control):
        d.ctrl[:] = u
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
        for x in (d.qpos, d.qvel, d.act):
            x[:] = x.astype(np.float32)
        d.qacc_warmstart[:] = 0.0
        out.append(np.rad2deg(d.qpos[limb.free_qadr]))
    return np.array(out)


def test_native_backend_integrates_with_the_models_integrator():
    """Native RK4 at 0.002 s follows a bare RK4 mj_step loop, and differs from Euler at 0.005 s."""
    runs = {}
    for integ, dt in (("euler", 0.005), ("rk4", 0.002)):
        limb = load_limb("right_leg", "paper", timestep=dt, integrator=integ)
        be = make_backend(limb, "native")
        assert be.n_substeps == round(0.01 / dt)
        q0 = np.asarray(limb.paper_to_qpos(np.asarray(limb.table.target) + np.array([15.0, -10, 10, 20, -15])),
                        np.float32)
        u = np.full(limb.n_muscles, 0.2, np.float32)
        s = be.init(jnp.asarray(q0[None]))
        step = jax.jit(be.step)
        got = []
        for _ in range(20):  # 0.2 s
            s = step(s, jnp.asarray(u[None]))
            got.append(np.rad2deg(np.asarray(s.qpos[0], np.float64)[limb.free_qadr]))
        got = np.array(got)
        ref = _bare_angles(limb, q0.astype(np.float64), u, 20, be.n_substeps)
        np.testing.assert_allclose(got, ref, atol=1e-3)  # degrees
        runs[integ] = got
    assert np.abs(runs["euler"] - runs["rk4"]).max() > 0.05  # the integrator really changed


def test_run_config_carries_the_physics_into_the_groups(monkeypatch):
    """What the CLI saves (run_config) rebuilds the same physics: Args(**saved) -> cli.rebuild -> build_groups."""
    from musclerl import sweep

    saved = cli.Args(limbs=("right_leg",), algorithms=("ngn",), fcms=("none",), integrator="rk4",
                     timestep=0.002).run_config()
    assert saved["integrator"] == "rk4" and saved["timestep"] == 0.002
    a = cli.Args(**{k: tuple(v) if isinstance(v, list) else v for k, v in saved.items()})
    built = []

    class Stop(Exception):
        pass

    def capture(*args, **kw):
        built.append(real(*args, **kw))
        raise Stop  # nothing to compile

    real = sweep.build_groups
    monkeypatch.setattr(sweep, "build_groups", capture)
    with pytest.raises(Stop):
        cli.rebuild(a)
    g = built[0][0]
    assert g.env.limb.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert g.env.backend.n_substeps == 5 and g.env.control_dt == pytest.approx(0.01)

"""Building the pruned limb models from myo-sim with ``mujoco.MjSpec``.

A limb model keeps the five free joint motions of the paper plus the joints kinematically coupled
to them by the model's joint equalities (the MoBL-ARMS ``shoulder1_r2`` counter-rotation, the knee's
translations and patella), locks every other joint (deleted: its body is welded at the reference
pose), disables contacts and drops muscles that cross none of the free joints. The *physics* model
also drops the sites, geoms and meshes no kept tendon uses; the *render* model keeps them, with the
same ``qpos`` layout.
"""

from __future__ import annotations

import contextlib
import io
import os
import warnings

import mujoco
import numpy as np

from .convention import JointTable, LimbConfigError

# Equalities removed even though both joints are kept: the coupling the paper's joint motion frees.
FREED_EQUALITIES = {"right_leg": ("knee_angle_rotation3_constraint_r",)}
# Subtrees deleted outright (bodies of the other leg).
DROPPED_SUBTREES = {"right_leg": ("femur_l",), "right_arm": ()}
GIRDLE_PREFIXES = ("sternoclavicular", "unrotscap", "acromioclavicular", "unrothum")


def _compile(spec: mujoco.MjSpec) -> mujoco.MjModel:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # myo-sim attaches with an empty prefix; harmless here
        return spec.compile()


def base_spec(model_name: str) -> mujoco.MjSpec:
    """The myo-sim model ``model_name`` ("myoarm_r", "myolegs") as an MjSpec, quietly."""
    from myo_sim.build.compose import build_spec

    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        stderr = os.dup(2)
        try:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 2)
                return build_spec(model_name)
        finally:
            os.dup2(stderr, 2)
            os.close(stderr)


def _kept_joints(spec: mujoco.MjSpec, table: JointTable, shoulder_rhythm: bool) -> tuple[set, list]:
    free = set(table.model_joint)
    names = {j.name for j in spec.joints}
    for jn in free:
        if jn not in names:
            raise LimbConfigError(f"{table.limb}: model joint {jn!r} of the table is not in {table.model_name}")
    freed = set(FREED_EQUALITIES.get(table.limb, ()))
    kept, couplings = set(free), []
    for eq in spec.equalities:
        if eq.type != mujoco.mjtEq.mjEQ_JOINT or eq.name in freed:
            continue
        if not shoulder_rhythm and eq.name.startswith(GIRDLE_PREFIXES):
            continue
        if eq.name2 in free:
            kept.add(eq.name1)
            couplings.append(eq.name)
    return kept, couplings


def _prune_joints(spec: mujoco.MjSpec, table: JointTable, kept: set, couplings: list) -> None:
    for root in DROPPED_SUBTREES.get(table.limb, ()):
        spec.delete(spec.body(root))
    for eq in list(spec.equalities):
        if eq.name not in couplings:
            spec.delete(eq)
    for j in list(spec.joints):
        if j.name not in kept:
            spec.delete(j)
    for jn, (lo, hi) in table.set_model_range.items():
        joint = spec.joint(jn)
        joint.range = np.deg2rad([lo, hi])
        joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    for g in spec.geoms:
        g.contype, g.conaffinity = 0, 0
    for p in list(spec.pairs):
        spec.delete(p)
    for x in list(spec.excludes):
        spec.delete(x)
    for s in list(spec.sensors):
        spec.delete(s)
    for k in list(spec.keys):
        spec.delete(k)


def crossing_muscles(model: mujoco.MjModel, free_qadr: np.ndarray, n_samples: int = 24, seed: int = 0) -> list:
    """Names of actuators whose length changes when the free joints move (they cross one)."""
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    lengths = []
    lo, hi = model.jnt_range[_qadr_to_jnt(model, free_qadr)].T
    for _ in range(n_samples):
        data.qpos[:] = model.qpos0
        data.qpos[free_qadr] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        mujoco.mj_transmission(model, data)
        lengths.append(data.actuator_length.copy())
    spread = np.ptp(np.array(lengths), axis=0)
    return [model.actuator(i).name for i in range(model.nu) if spread[i] > 1e-7]


def _qadr_to_jnt(model: mujoco.MjModel, qadr: np.ndarray) -> np.ndarray:
    return np.array([int(np.nonzero(model.jnt_qposadr == a)[0][0]) for a in qadr])


def _prune_muscles(spec: mujoco.MjSpec, keep: list) -> None:
    keep = set(keep)
    for a in list(spec.actuators):
        if a.name not in keep:
            tendon = a.target if a.trntype == mujoco.mjtTrn.mjTRN_TENDON else None
            spec.delete(a)
            if tendon:
                spec.delete(spec.tendon(tendon))
    for t in list(spec.tendons):
        if not any(a.target == t.name for a in spec.actuators):
            spec.delete(t)


def _prune_unused_elements(spec: mujoco.MjSpec, model: mujoco.MjModel) -> None:
    """Drop sites, geoms, meshes, materials and textures no tendon path uses (physics model only)."""
    for b in spec.bodies:
        if b.name == "world":
            continue
        i = model.body(b.name).id
        b.mass, b.ipos, b.iquat = model.body_mass[i], model.body_ipos[i], model.body_iquat[i]
        b.inertia, b.explicitinertial = model.body_inertia[i], True
        b.fullinertia = np.full(6, np.nan)
    used_site, used_geom = set(), set()
    for w in range(model.nwrap):
        t, oid = int(model.wrap_type[w]), int(model.wrap_objid[w])
        if t == int(mujoco.mjtWrap.mjWRAP_SITE):
            used_site.add(model.site(oid).name)
        elif t in (int(mujoco.mjtWrap.mjWRAP_SPHERE), int(mujoco.mjtWrap.mjWRAP_CYLINDER)):
            used_geom.add(model.geom(oid).name)
            side = int(model.wrap_prm[w])
            if side >= 0:
                used_site.add(model.site(side).name)
    for s in list(spec.sites):
        if s.name not in used_site:
            spec.delete(s)
    for g in list(spec.geoms):
        if g.name not in used_geom:
            spec.delete(g)
        else:
            g.material = ""
    for coll in (spec.meshes, spec.materials, spec.textures, spec.cameras, spec.lights):
        for x in list(coll):
            spec.delete(x)


BICEPS_PATHS = ("myo-sim", "elbow_cylinder")
_ELBOW_CYLINDER = "ElbowBICBRD_ellipsoid_wrap"  # myo-sim's elbow wrap of BRD (radius 1.5 cm, about the elbow)
_ELBOW_SIDE = "Elbow_BIC_BRD_ellipsoid_BICshort_5_sidesite_r"
_TENDON_PROPS = ("width", "rgba", "group", "material", "limited", "range", "actfrclimited", "actfrcrange", "margin",
                 "stiffness", "damping", "frictionloss", "armature", "springlength", "solref_limit", "solimp_limit",
                 "solref_friction", "solimp_friction", "userdata")
_BICEPS = {"BICshort_tendon": None, "BIClong_tendon": "BIClong_BIClong-P8_r"}  # tendon -> site the wrap follows


def wrap_biceps_on_elbow_cylinder(spec: mujoco.MjSpec) -> None:
    """Route both biceps heads over myo-sim's elbow cylinder (the one BRD wraps) instead of as shipped.

    As shipped, BICshort wraps a 1.6-cm sphere and BIClong nothing at the elbow (the XML defines an ellipsoid for
    it that its tendon does not use). With the forearm fully pronated (the NBP) both moment arms turn extending
    near full extension (+0.8 cm/rad at ELV = 0, shoulder at the NBP); at ELW 90, the posture of Pigeon et al.
    (1996), they are ≈ +0.1 against the data's −1.5 (flexing) for the whole biceps. On the cylinder, both with
    BICshort's side site (BRD's too), they flex there (at ELV = 0: BIClong / BICshort −0.85 / −0.93 cm/rad
    pronated, −0.44 / −0.51 at ELW 90) and are unchanged from 30° of flexion on. Rebuilds the two tendons (they
    move to the end of the tendon list; everything else addresses them through their actuators). Raises
    LimbConfigError if the model lacks a part.
    """
    for name, after in _BICEPS.items():
        old = spec.tendon(name)
        if old is None:
            raise LimbConfigError(f"biceps_path: the model has no tendon {name!r}")
        path = [(int(w.type), w.target.name, getattr(w.sidesite, "name", "")) for w in old.path]
        props = {k: np.copy(getattr(old, k)) if isinstance(getattr(old, k), np.ndarray) else getattr(old, k)
                 for k in _TENDON_PROPS}
        spec.delete(old)
        new = spec.add_tendon(name=name)
        for k, v in props.items():
            setattr(new, k, v)
        inserted = 0
        for kind, target, side in path:
            if kind == int(mujoco.mjtWrap.mjWRAP_SITE):
                new.wrap_site(target)
            elif target.startswith("Elbow_BIC_BRD"):
                new.wrap_geom(_ELBOW_CYLINDER, _ELBOW_SIDE)
                inserted += 1
            else:
                new.wrap_geom(target, side)
            if target == after:
                new.wrap_geom(_ELBOW_CYLINDER, _ELBOW_SIDE)
                inserted += 1
        if inserted != 1:
            raise LimbConfigError(f"biceps_path: {name!r} has {inserted} elbow wraps to route, expected 1 "
                                  "(myo-sim's biceps paths changed)")


def build_models(
    table: JointTable,
    muscles: list | None,
    *,
    shoulder_rhythm: bool,
    timestep: float,
    integrator: int = mujoco.mjtIntegrator.mjINT_EULER,
    biceps_path: str = "myo-sim",
) -> tuple[mujoco.MjModel, mujoco.MjModel, list, list]:
    """Compile (physics model, render model, kept muscle names, coupling equality names).

    ``muscles`` None keeps every muscle that crosses a free joint; a list keeps exactly those
    (each must cross one). ``timestep`` is the physics substep in seconds.
    """
    if biceps_path not in BICEPS_PATHS:
        raise LimbConfigError(f"unknown biceps_path {biceps_path!r}; known: {list(BICEPS_PATHS)}")
    spec = base_spec(table.model_name)
    if biceps_path == "elbow_cylinder" and table.model_name == "myoarm_r":
        wrap_biceps_on_elbow_cylinder(spec)
    kept, couplings = _kept_joints(spec, table, shoulder_rhythm)
    _prune_joints(spec, table, kept, couplings)
    spec.option.timestep = timestep
    spec.option.integrator = integrator
    full = _compile(spec)
    free_qadr = np.array([full.joint(j).qposadr[0] for j in table.model_joint])
    crossing = crossing_muscles(full, free_qadr)
    if muscles is None:
        muscles = crossing
    else:
        all_names = {full.actuator(i).name for i in range(full.nu)}
        for name in muscles:
            if name not in all_names:
                raise LimbConfigError(f"{table.limb}: unknown muscle {name!r} (not an actuator of {table.model_name})")
            if name not in crossing:
                raise LimbConfigError(f"{table.limb}: muscle {name!r} crosses none of the free joints")
        muscles = [m for m in crossing if m in set(muscles)]
    _prune_muscles(spec, muscles)
    render = _compile(spec)
    mass_before = {render.body(i).name: render.body_mass[i] for i in range(render.nbody)}
    _prune_unused_elements(spec, render)
    for name in muscles:
        spec.add_sensor(
            name=f"len_{name}", type=mujoco.mjtSensor.mjSENS_ACTUATORPOS, objtype=mujoco.mjtObj.mjOBJ_ACTUATOR,
            objname=name,
        )
    physics = _compile(spec)
    for i in range(physics.nbody):
        name = physics.body(i).name
        if not np.isclose(physics.body_mass[i], mass_before[name]):
            raise RuntimeError(f"pruning geoms changed the mass of body {name!r}")
    return physics, render, muscles, couplings

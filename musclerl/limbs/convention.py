"""The joint-motion table and the paper <-> model angle conventions.

The table (``assets/joint_motions.toml``) is data: one row per paper joint motion with its model
joint, the linear map (sign, offset) or the shoulder conversion, ranges and the NBP target.
Conversion functions are written in ``jax.numpy`` so they run inside jitted code and, on NumPy
input, outside it; velocities are converted exactly with ``jax.jvp``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ASSETS = Path(__file__).resolve().parents[2] / "assets"
TABLE_FILE = ASSETS / "joint_motions.toml"
LIMBS = ("right_arm", "right_leg")
_EPS = 1e-6


class LimbConfigError(ValueError):
    """A limb, joint, muscle name or joint-motion table entry is invalid."""


@dataclass(frozen=True)
class JointTable:
    """Joint motions of one limb, in the paper's order (shapes are (J,) unless noted).

    Angles are in degrees. ``kind[j]`` is "linear" (``model = sign*paper + offset``) or
    "shoulder" (SHV/SHW <-> plane of elevation/elevation, see the TOML header).
    """

    limb: str
    model_name: str
    base_body: str
    codes: tuple[str, ...]
    names: tuple[str, ...]
    kind: tuple[str, ...]
    model_joint: tuple[str, ...]
    sign: np.ndarray
    offset: np.ndarray
    paper_range: np.ndarray  # (J, 2)
    sample_range: np.ndarray  # (J, 2)
    target: np.ndarray
    set_model_range: dict[str, tuple[float, float]]

    @property
    def n(self) -> int:
        return len(self.codes)

    @property
    def shoulder(self) -> tuple[int, int] | None:
        """Indices of (SHV, SHW) when the limb has the shoulder pair, else None."""
        if "shoulder" not in self.kind:
            return None
        return self.codes.index("SHV"), self.codes.index("SHW")

    def index(self, code: str) -> int:
        """Position of a paper joint code (e.g. "ELV"); raises LimbConfigError if unknown."""
        if code not in self.codes:
            raise LimbConfigError(f"unknown joint motion {code!r} for {self.limb}; known: {list(self.codes)}")
        return self.codes.index(code)


def load_table(limb: str, path: Path | str = TABLE_FILE) -> JointTable:
    """Read and validate the joint-motion table of ``limb`` ("right_arm" or "right_leg")."""
    if limb not in LIMBS:
        raise LimbConfigError(f"unknown limb {limb!r}; known limbs: {list(LIMBS)}")
    with open(path, "rb") as f:
        data = tomllib.load(f)
    if limb not in data:
        raise LimbConfigError(f"joint-motion table {path} has no section [{limb}]")
    sec = data[limb]
    rows = sec.get("joint", [])
    if len(rows) != 5:
        raise LimbConfigError(f"{limb}: expected 5 joint motions in {path}, found {len(rows)}")
    req = ("code", "name", "kind", "model_joint", "paper_range", "sample_range", "target")
    for r in rows:
        for k in req:
            if k not in r:
                raise LimbConfigError(f"{limb}: joint entry {r.get('code', '?')} lacks field {k!r}")
        if r["kind"] not in ("linear", "shoulder"):
            raise LimbConfigError(f"{limb}: joint {r['code']} has unknown kind {r['kind']!r}")
        lo, hi = r["sample_range"]
        if not lo < hi:
            raise LimbConfigError(f"{limb}: joint {r['code']} sample_range {r['sample_range']} is empty")
    kinds = [r["kind"] for r in rows]
    if kinds.count("shoulder") not in (0, 2):
        raise LimbConfigError(f"{limb}: the shoulder conversion needs exactly the SHV and SHW rows")
    return JointTable(
        limb=limb,
        model_name=sec["model"],
        base_body=sec["base_body"],
        codes=tuple(r["code"] for r in rows),
        names=tuple(r["name"] for r in rows),
        kind=tuple(kinds),
        model_joint=tuple(r["model_joint"] for r in rows),
        sign=np.array([r.get("sign", 1.0) for r in rows], np.float64),
        offset=np.array([r.get("offset", 0.0) for r in rows], np.float64),
        paper_range=np.array([r["paper_range"] for r in rows], np.float64),
        sample_range=np.array([r["sample_range"] for r in rows], np.float64),
        target=np.array([r["target"] for r in rows], np.float64),
        set_model_range={r["model_joint"]: tuple(r["set_model_range"]) for r in rows if "set_model_range" in r},
    )


def shoulder_paper_to_model(shv_deg, shw_deg):
    """SHV (flexion negative) and SHW (abduction positive), degrees -> (plane φ, elevation β) degrees."""
    f = jnp.deg2rad(-jnp.asarray(shv_deg))
    a = jnp.deg2rad(jnp.asarray(shw_deg))
    dx, dy, dz = jnp.cos(a) * jnp.sin(f), -jnp.cos(a) * jnp.cos(f), jnp.sin(a)
    phi = jnp.arctan2(dx, dz)
    beta = jnp.arccos(jnp.clip(-dy, -1.0 + _EPS, 1.0 - _EPS))
    return jnp.rad2deg(phi), jnp.rad2deg(beta)


def shoulder_model_to_paper(phi_deg, beta_deg):
    """Plane of elevation φ and elevation β (degrees) -> (SHV, SHW) in the paper's degrees."""
    phi, beta = jnp.deg2rad(jnp.asarray(phi_deg)), jnp.deg2rad(jnp.asarray(beta_deg))
    dx, dy, dz = jnp.sin(beta) * jnp.sin(phi), -jnp.cos(beta), jnp.sin(beta) * jnp.cos(phi)
    f = jnp.arctan2(dx, -dy)
    a = jnp.arcsin(jnp.clip(dz, -1.0 + _EPS, 1.0 - _EPS))
    return -jnp.rad2deg(f), jnp.rad2deg(a)


def paper_to_model_deg(table: JointTable, paper_deg):
    """Paper joint angles (..., J) in degrees -> the five model joint angles (..., J) in degrees."""
    p = jnp.asarray(paper_deg)
    out = table.sign * p + table.offset
    sh = table.shoulder
    if sh is not None:
        phi, beta = shoulder_paper_to_model(p[..., sh[0]], p[..., sh[1]])
        out = out.at[..., sh[0]].set(phi).at[..., sh[1]].set(beta)
    return out


def model_to_paper_deg(table: JointTable, model_deg):
    """Model joint angles (..., J) in degrees -> paper joint angles (..., J) in degrees."""
    q = jnp.asarray(model_deg)
    out = (q - table.offset) * table.sign
    sh = table.shoulder
    if sh is not None:
        shv, shw = shoulder_model_to_paper(q[..., sh[0]], q[..., sh[1]])
        out = out.at[..., sh[0]].set(shv).at[..., sh[1]].set(shw)
    return out


def model_to_paper_state(table: JointTable, model_rad, model_vel_rad):
    """Model angles (rad) and velocities (rad/s), shape (..., J) -> paper angles (deg), velocities (deg/s)."""
    return jax.jvp(
        lambda q: model_to_paper_deg(table, jnp.rad2deg(q)), (jnp.asarray(model_rad),), (jnp.asarray(model_vel_rad),)
    )

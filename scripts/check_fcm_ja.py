"""Check the FCM–JA coefficients of Appendix A against the model's moment arms at the NBP.

With dθ = target − current (``ja_sign = +1``), a muscle whose coefficient pc_mj is positive gets a
higher ceiling when joint motion j must move in its positive direction, so it should be a muscle whose
moment arm about j is positive. This script counts, per limb, the (muscle, joint) terms whose signs agree
and lists those that disagree. Output: Markdown on stdout and in ``docs/fcm_ja_check.md``.

    python scripts/check_fcm_ja.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from musclerl.feedback import ja_matrix
from musclerl.limbs import load_limb
from musclerl.limbs.moments import moment_arms

MIN_ARM_CM = 0.1  # moment arms smaller than this (cm/rad) are reported as "≈0", not as a disagreement


def check(limb_name: str) -> tuple[list[str], int, int, int]:
    """Markdown rows, and the counts (agree, disagree, ≈0) for ``limb_name``."""
    limb = load_limb(limb_name, "paper")
    coef, _ = ja_matrix(limb_name, limb.muscles, limb.codes)
    at = limb.table.target.copy()
    if "ELW" in limb.codes:
        at[limb.codes.index("ELW")] = 90.0  # the NBP's forearm sits at the pronation limit
    r = moment_arms(limb, at)
    rows, agree, disagree, small = [], 0, 0, 0
    for m, name in enumerate(limb.muscles):
        for j, code in enumerate(limb.codes):
            if coef[m, j] == 0:
                continue
            if abs(r[m, j]) < MIN_ARM_CM:
                small += 1
                verdict = "≈0"
            elif np.sign(r[m, j]) == np.sign(coef[m, j]):
                agree += 1
                continue
            else:
                disagree += 1
                verdict = "disagree"
            rows.append(f"| {limb_name} | {name} | {code} | {coef[m, j]:+.1f} | {r[m, j]:+.2f} | {verdict} |")
    return rows, agree, disagree, small


def main() -> None:
    """Print and write the report."""
    lines = ["# FCM–JA coefficients vs model moment arms (dθ = target − current)", "",
             "Moment arms r = −dl/dθ in cm/rad at the NBP (ELW at 90° mid-range), paper convention.", "",
             "| limb | terms agreeing | disagreeing | moment arm ≈ 0 |", "|---|---|---|---|"]
    detail = ["", "| limb | muscle | joint | pc | r (cm/rad) | verdict |", "|---|---|---|---|---|---|"]
    for limb in ("right_arm", "right_leg"):
        rows, a, d, s = check(limb)
        lines.append(f"| {limb} | {a} | {d} | {s} |")
        detail += rows
    text = "\n".join(lines + detail) + "\n"
    print(text)
    out = Path(__file__).resolve().parents[1] / "docs" / "fcm_ja_check.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text(text)


if __name__ == "__main__":
    main()

"""The same seed and config give bit-identical results in two separate processes; another seed does not."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--limbs", "right_leg", "--algorithms", "ngn", "--fcms", "ml", "--ml-variants", "reflex",
        "--seeds", "2", "--trials", "2"]


def _run(out: Path, *extra: str) -> bytes:
    subprocess.run([sys.executable, str(ROOT / "scripts" / "train.py"), *TINY, *extra, "--out", str(out)],
                   check=True, capture_output=True, cwd=ROOT)
    return (out / "metrics.jsonl").read_bytes()


def test_two_processes_bit_identical(tmp_path):
    a = _run(tmp_path / "a")
    b = _run(tmp_path / "b")
    c = _run(tmp_path / "c", "--seed", "1")
    assert a == b
    assert a != c

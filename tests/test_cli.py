"""scripts/train.py end to end on a tiny run: bad input, outputs, checkpoints and resume."""

import json
from pathlib import Path

import pytest

from musclerl import checkpoint, cli

TINY = ["--limbs", "right_arm", "--algorithms", "ngn", "--fcms", "ml", "none", "--ml-variants", "reflex",
        "--seeds", "2", "--trials", "4", "--checkpoint-every", "2"]


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--limbs", "right_hand"], "--limbs"),
        (["--algorithms", "ppo"], "--algorithms"),
        (["--fcms", "emg"], "--fcms"),
        (["--ml-variants", "both"], "--ml-variants"),
        (["--seeds", "0"], "--seeds"),
        (["--trials", "-3"], "--trials"),
        (["--backend", "bullet"], "--backend"),
        (["--ngn-layout", "hex"], "--ngn-layout"),
        (["--checkpoint-every", "0"], "--checkpoint-every"),
        (["--resume", "--overwrite"], "conflict"),
    ],
)
def test_bad_arguments_exit_before_compiling(tmp_path, capsys, argv, needle):
    out = tmp_path / "run"
    assert cli.main(argv + ["--out", str(out)]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


def test_existing_run_is_not_overwritten(tmp_path, capsys):
    (tmp_path / "x.txt").write_text("other run")
    assert cli.main(["--out", str(tmp_path)]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert (tmp_path / "x.txt").read_text() == "other run"


def _metrics(run):
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("full")
    assert cli.main(TINY + ["--out", str(run), "--overwrite"]) == 0
    return run


def test_outputs(full_run):
    rows = _metrics(full_run)
    assert len(rows) == 2 * 2 * 4  # conditions x seeds x trials
    assert {r["fcm"] for r in rows} == {"ml", "none"}
    header = (full_run / "table2.csv").read_text().splitlines()[0].split(",")
    for col in ("limb", "algorithm", "fcm", "variant", "seed", "trial", "stabilized", "stabilized_strict"):
        assert col in header
    cfg = json.loads((full_run / "config.json").read_text())
    assert cfg["versions"]["mujoco"] == cfg["versions"]["mujoco-mjx"]
    assert checkpoint.latest(full_run / "checkpoints") == 4


def test_resume_after_interruption_is_identical(full_run, tmp_path, monkeypatch):
    run = tmp_path / "cut"
    real_save = checkpoint.save

    def save_then_die(directory, done, *a, **k):
        real_save(directory, done, *a, **k)
        if done == 2:
            raise KeyboardInterrupt("killed mid-run")

    monkeypatch.setattr(checkpoint, "save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        cli.main(TINY + ["--out", str(run)])
    monkeypatch.setattr(checkpoint, "save", real_save)
    assert checkpoint.latest(run / "checkpoints") == 2
    assert cli.main(TINY + ["--out", str(run), "--resume"]) == 0
    assert _metrics(run) == _metrics(full_run)


def test_resume_refuses_other_config(full_run, capsys):
    argv = [a if a != "reflex" else "printed" for a in TINY]
    assert cli.main(argv + ["--out", str(full_run), "--resume"]) == 2
    assert "different configuration" in capsys.readouterr().err


def test_resume_refuses_corrupt_checkpoint(full_run, tmp_path, capsys):
    import shutil

    run = tmp_path / "corrupt"
    shutil.copytree(full_run, run)
    for f in (run / "checkpoints" / "4").rglob("*"):
        if f.is_file() and f.stat().st_size > 0 and "state" in str(f):
            f.write_bytes(b"\0" * 7)
    assert cli.main(TINY + ["--out", str(run), "--resume"]) == 2
    assert "checkpoint" in capsys.readouterr().err


def test_sweep_is_traced_once():
    from musclerl.sweep import Sweep, build_groups

    groups = build_groups(["right_arm"], ["ngn", "td3"], ["ml", "none"], ["reflex"])
    sweep = Sweep(groups, n_trials=2, n_seeds=1, progress=False)
    carry = sweep.init()
    carry, a = sweep.run(carry, 0, 1)
    carry, b = sweep.run(carry, 1, 1)
    assert sweep.trace_count == 1
    assert a["right_arm/ngn"].stabilized.shape == (2, 1, 1, 1)  # (condition, seed, trial, env)


def test_report_rewrites_figures_from_checkpoint(full_run):
    import runpy

    report = runpy.run_path(str(Path(__file__).resolve().parents[1] / "scripts" / "report.py"))
    (full_run / "table2.md").unlink()
    assert report["main"]([str(full_run)]) == 0
    assert "| right_arm | ngn | ml | reflex |" in (full_run / "table2.md").read_text()
    figs = {p.name for p in (full_run / "figures").iterdir()}
    assert {"table2_heatmap.png", "learning_right_arm_ngn.png", "timehist_right_arm_ngn_ml_reflex.png"} <= figs
    assert report["main"]([str(full_run / "nope")]) == 2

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


def _state(run, step):
    import orbax.checkpoint as ocp

    return ocp.StandardCheckpointer().restore((run / "checkpoints" / str(step) / "state").resolve())


def test_divergence_inside_training_is_reset_and_counted(full_run, tmp_path, monkeypatch):
    """Faults injected into the physics of a training run: a huge velocity (learner ml/seed 1 in trial 1, and
    none/seed 1 in trial 4) and a NaN (none/seed 1 in trial 2). Each is detected, that environment restarted from
    its trial's start and counted in metrics.jsonl and table2.md; the other learners' trajectories and weights
    are bit-identical to the clean run (``full_run``), and every learner's weights stay finite."""
    import jax
    import numpy as np

    from musclerl import sweep
    from musclerl.physics.native import NativeBackend

    steps = 200
    faults = {120: ((0, 1, 0), 1e12), steps + 50: ((1, 1, 0), np.nan), 3 * steps + 100: ((1, 1, 0), 1e12)}

    class Faulty(NativeBackend):
        calls = 0

        def _host(self, *x, advance):
            out = super()._host(*x, advance=advance)
            if advance:
                self.calls += 1
                assert out[1].shape[:3] == (2, 2, 1)  # (condition, seed, env) rows of one host call
                if self.calls in faults:
                    idx, value = faults[self.calls]
                    out[1][idx] = value  # qvel of that environment
            return out

    monkeypatch.setattr(sweep, "make_backend", lambda limb, name="auto": Faulty(limb.model, impl="callback"))
    run = tmp_path / "faulty"
    assert cli.main(TINY + ["--out", str(run)]) == 0

    resets = {(r["fcm"], r["seed"], r["trial"]): r["nan_resets"] for r in _metrics(run)}
    expect = {("ml", 1, 1): 1, ("none", 1, 2): 1, ("none", 1, 4): 1}
    assert {k: v for k, v in resets.items() if v} == expect
    table = (run / "table2.md").read_text().splitlines()
    nan_col = {row.split("|")[1].strip(): row.split("|")[-2].strip()
               for row in table if row.startswith("| right_arm ngn")}
    assert nan_col == {"right_arm ngn ml reflex": "1", "right_arm ngn none": "2"}

    clean, bad = np.load(full_run / "histories.npz"), np.load(run / "histories.npz")
    a_clean, a_bad = clean["right_arm__ngn__angle"], bad["right_arm__ngn__angle"]  # (C, S, trial, step, E, J)
    assert np.isfinite(a_bad).all()
    np.testing.assert_array_equal(a_bad[:, 0], a_clean[:, 0])  # seed-0 learners: untouched
    np.testing.assert_array_equal(a_bad[0, 1, 0, :119], a_clean[0, 1, 0, :119])  # before the fault
    assert np.abs(a_bad[0, 1, 0, 119] - a_clean[0, 1, 0, 119]).max() > 0  # restarted at the fault
    np.testing.assert_array_equal(a_bad[1, 1, 0], a_clean[1, 1, 0])
    np.testing.assert_array_equal(a_bad[1, 1, 1, :49], a_clean[1, 1, 1, :49])

    w_clean, w_bad = _state(full_run, 4)["carry"]["right_arm/ngn"], _state(run, 4)["carry"]["right_arm/ngn"]
    for x in jax.tree.leaves(w_bad):
        assert np.isfinite(x).all()
    compared = changed = 0
    for xc, xb in zip(jax.tree.leaves(w_clean), jax.tree.leaves(w_bad), strict=True):
        if xc.ndim >= 2 and xc.shape[:2] == (2, 2):  # (condition, seed, ...) learner state
            np.testing.assert_array_equal(xb[:, 0], xc[:, 0])
            compared += 1
            changed += not np.array_equal(xb[:, 1], xc[:, 1])
    assert compared >= 4 and changed >= 2  # the faulted learners did learn from other trajectories


def test_format_1_checkpoint_restores_with_basis_major_weights(full_run, tmp_path):
    """A checkpoint written before the format record stored the NGN actor weights (K, M); restore transposes them."""
    import shutil

    import jax
    import numpy as np

    args = cli.args_of_run(full_run)
    _, _, carry, logs = cli.rebuild(args)
    step, new, new_logs = checkpoint.restore(full_run / "checkpoints", carry, logs, args.run_config(),
                                             defaults=cli.checkpoint_defaults)
    assert checkpoint.format_version(full_run / "checkpoints", step) == checkpoint.FORMAT_VERSION == 2
    w = np.asarray(new["right_arm/ngn"].agent.w)
    assert w.shape[-2:] == (20, 144) and np.any(w != 0)  # (M, K), and learned

    legacy = tmp_path / "legacy"
    checkpoint.save(legacy, step, checkpoint._ngn_weights_swapped(new), new_logs, args.run_config())
    shutil.rmtree(legacy / str(step) / "format")  # what a writer without the format record left
    checkpoint._write_manifest(legacy / str(step))
    assert checkpoint.format_version(legacy, step) == 1
    _, old, _ = checkpoint.restore(legacy, carry, logs, args.run_config(), defaults=cli.checkpoint_defaults)
    for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(old), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

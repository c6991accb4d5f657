"""report() on synthetic run folders: every file, the hand-computed numbers, and graceful degradation."""

import json
import re

import numpy as np
import pytest

from sb3_uacer.envs import RobustnessGrid
from sb3_uacer.evaluation import RobustnessRecord, load_robustness_record
from sb3_uacer.evaluation.report import load_runs, report

GRID = RobustnessGrid("mass", (0.5, 1.5), "length", (0.5, 1.5))


def _run(root, task: str, method: str, seed: int, robustness: list[float], worst_case=None, **config) -> None:
    """A seed folder whose evaluations at iterations 5, 10, ... return ``robustness[i]`` at every point."""
    folder = root / task / method / f"seed_{seed}"
    record = RobustnessRecord.empty(GRID, 1, False, 0)
    for index, value in enumerate(robustness):
        record = record.append(5 * (index + 1), 100 * (index + 1), np.full((2, 2, 1), value), 0.1)
    record.save(folder / "robustness.npz")
    if worst_case is not None:
        payload = {"mean_return": worst_case, "std_return": 1.0, "n_episodes": 20}
        (folder / "worst_case.json").write_text(json.dumps(payload))
    (folder / "config.json").write_text(json.dumps({"method": method, "task": task, "seed": seed, **config}))


@pytest.fixture
def runs_dir(tmp_path):
    root = tmp_path / "runs"
    # stability per seed (the mean of the decreases): 20% (then an increase); 50% (then none)
    _run(root, "Pendulum", "UACER", 0, [10.0, 8.0, 9.0], 100.0, n_critics=5, family="UACER")
    _run(root, "Pendulum", "UACER", 1, [10.0, 5.0, 5.0], 110.0, n_critics=5, family="UACER")
    _run(root, "Pendulum", "UACER-K2", 0, [4.0, 6.0, 8.0], n_critics=2, family="UACER")
    _run(root, "Pendulum", "QARL", 0, [2.0, 4.0, 3.0], 50.0, n_critics=None)  # 25%
    _run(root, "Pendulum", "QARL", 1, [1.0, 2.0], n_critics=None)  # 0
    (root / "Pendulum" / "QARL" / "seed_2").mkdir()
    (root / "Pendulum" / "QARL" / "seed_2" / "robustness.npz").write_text("torn")
    (root / "Pendulum" / "QARL" / "notes").mkdir()
    _run(root, "CartpoleSwingupSparse", "QARL", 0, [1.0])
    (root / "CartpoleSwingupSparse" / "QARL" / "seed_0" / "config.json").write_text(json.dumps({"seed": 7}))
    return root


def test_report_writes_every_file_with_the_hand_computed_numbers(runs_dir, tmp_path):
    out = tmp_path / "out"
    result = report(runs_dir, out)
    stems = ["curves_Pendulum", "heatmaps_Pendulum", "k_analysis_Pendulum_UACER"]
    stems += ["curves_CartpoleSwingupSparse", "heatmaps_CartpoleSwingupSparse"]
    expected = {f"{stem}.{ext}" for stem in stems for ext in ("png", "pdf")}
    expected |= {
        f"{name}.{ext}" for name in ("stability", "robustness", "worst_case") for ext in ("md", "tex")
    }
    expected |= {"summary.json", "report.md"}
    assert {path.name for path in result.files} == expected
    assert {path.name for path in out.iterdir()} == expected
    assert all(path.stat().st_size > 0 for path in result.files)

    stability = (out / "stability.md").read_text().splitlines()
    assert stability[0] == "| Method | Pendulum |"  # the cartpole run has one evaluation: no stability
    assert stability[2:] == [
        "| QARL | <u>12.500 ± 12.500</u> |",
        "| UACER | 35.000 ± 15.000 |",
        "| UACER-K2 | **0.000 (n=1)** |",
    ]
    robustness = (out / "robustness.md").read_text().splitlines()
    assert robustness[2:] == [
        # the only method on cartpole; on Pendulum seed 1 stopped at iteration 10: not a final number
        "| QARL | **1.000 (n=1)** | 3.000 (n=1) |",
        "| UACER | — | <u>7.000 ± 2.000</u> |",
        "| UACER-K2 | — | **8.000 (n=1)** |",
    ]
    worst_case = (out / "worst_case.md").read_text().splitlines()
    assert worst_case[2:] == ["| QARL | <u>50.000 (n=1)</u> |", "| UACER | **105.000 ± 5.000** |"]
    assert "{\\boldmath $105.000\\pm5.000$}" in (out / "worst_case.tex").read_text()

    summary = json.loads((out / "summary.json").read_text())
    assert summary["Pendulum"]["UACER"] == {
        "seeds": [0, 1],
        "stability": {"mean": 35.0, "sem": 15.0, "n": 2},
        "final_robustness": {"mean": 7.0, "sem": 2.0, "n": 2},
        "worst_case_return": {"mean": 105.0, "sem": 5.0, "n": 2},
    }
    assert summary["CartpoleSwingupSparse"]["QARL"]["stability"] is None

    notes = "\n".join(result.notes)
    for fragment in (
        "seed_2/robustness.npz: unreadable",
        "QARL/notes: not a seed_<n> folder",
        "seed_0/config.json: seed 7 differs from the folder's 0",
        "Pendulum/UACER-K2: no worst_case.json",
        "CartpoleSwingupSparse/QARL/seed_0: one evaluation only",
        "Pendulum/UACER-K2: one seed with a record",
        "QARL/seed_1 last evaluated at 10 (the others at 15); left out of the final robustness",
    ):
        assert fragment in notes
    report_md = (out / "report.md").read_text()
    assert "\n".join(stability) in report_md and "- [curves_Pendulum.png](curves_Pendulum.png)" in report_md
    assert "seed_2/robustness.npz: unreadable" in report_md
    assert "mean ± standard error over seeds" in report_md.splitlines()[2]


def test_report_selects_and_orders_methods(runs_dir, tmp_path):
    result = report(runs_dir, tmp_path / "out", methods=["UACER", "QARL"])
    assert (tmp_path / "out" / "robustness.md").read_text().splitlines()[2].startswith("| UACER |")
    assert not any(path.name.startswith("k_analysis") for path in result.files)  # K = 2 left out
    runs, _ = load_runs(runs_dir)
    assert sorted({run.method for run in runs}) == ["QARL", "UACER", "UACER-K2"]


def test_a_single_seed_without_worst_case_degrades_gracefully(tmp_path):
    _run(tmp_path / "runs", "Pendulum", "SAC", 3, [5.0, 4.0])
    result = report(tmp_path / "runs", tmp_path / "out")
    names = {path.name for path in result.files}
    assert {"stability.md", "robustness.md", "curves_Pendulum.png", "heatmaps_Pendulum.pdf"} <= names
    assert not any(name.startswith("worst_case") for name in names)
    assert "no worst_case results; no worst_case table" in result.notes
    assert (tmp_path / "out" / "stability.md").read_text().splitlines()[2] == "| SAC | **20.000 (n=1)** |"


def test_runs_broken_as_a_killed_study_leaves_them_are_named_and_left_out(tmp_path):
    root = tmp_path / "runs"
    _run(root, "Pendulum", "SAC", 0, [5.0, 4.0], 60.0)
    _run(root, "Pendulum", "SAC", 1, [6.0], float("nan"), n_critics=2.5)
    RobustnessRecord.empty(GRID, 1, False, 0).save(root / "Pendulum" / "SAC" / "seed_2" / "robustness.npz")
    (root / "Pendulum" / "SAC" / "seed_2" / "worst_case.json").write_text('{"mean_return": ')  # cut short
    (root / "Pendulum" / "SAC" / "seed_3").mkdir()
    (root / "Pendulum" / "SAC" / "seed_3" / "worst_case.json").write_text("[1, 2]")
    result = report(root, tmp_path / "out")
    seeds = [root / "Pendulum" / "SAC" / f"seed_{n}" for n in range(4)]
    for note in (
        f"{seeds[1] / 'worst_case.json'}: no finite mean_return; ignored",
        f"{seeds[1] / 'config.json'}: n_critics 2.5 is not an integer; ignored",
        f"{seeds[2] / 'robustness.npz'}: no evaluation yet; ignored",
        f"{seeds[3] / 'worst_case.json'}: not a JSON object; ignored",
        f"{seeds[3]}: no robustness.npz and no worst_case.json; skipped",
    ):
        assert note in result.notes
    assert any(note.startswith(f"{seeds[2] / 'worst_case.json'}: unreadable (") for note in result.notes)
    runs, _ = load_runs(root)
    assert sorted(run.seed for run in runs) == [0, 1]  # seed 1 keeps its record; 2 and 3 have nothing left
    assert "60.000 (n=1)" in (tmp_path / "out" / "worst_case.md").read_text()  # seed 1's NaN left out


def test_an_empty_runs_folder_gives_a_report_with_a_note_and_a_missing_one_raises(tmp_path):
    (tmp_path / "runs").mkdir()
    result = report(tmp_path / "runs", tmp_path / "out")
    assert [path.name for path in result.files] == ["summary.json", "report.md"]
    assert f"no runs found in {tmp_path / 'runs'}" in result.notes
    with pytest.raises(
        FileNotFoundError, match=rf"^runs folder {re.escape(str(tmp_path / 'missing'))} does not exist$"
    ):
        report(tmp_path / "missing", tmp_path / "out")


def test_the_report_refuses_worst_case_results_of_different_protocols(tmp_path):
    root = tmp_path / "runs"
    protocol = {
        "attacker": "sb3_uacer.uacer_sac.uacer_sac:UACERSAC",
        "attacker_settings": {"batch_size": 256},
        "n_iterations": 10,
        "episodes_per_iteration": 5,
        "n_eval_episodes": 20,
        "deterministic": False,
        "seed": 0,
    }
    for method, seed, changes in (
        ("UACER", 0, {}),
        ("UACER", 1, {"seed": 1}),
        ("QARL", 0, {"n_iterations": 5}),
    ):
        _run(root, "Pendulum", method, seed, [1.0, 2.0], 10.0)
        payload = {
            "mean_return": 10.0,
            "std_return": 1.0,
            "n_episodes": 20,
            "protocol": {**protocol, **changes},
        }
        (root / "Pendulum" / method / f"seed_{seed}" / "worst_case.json").write_text(json.dumps(payload))
    with pytest.raises(
        ValueError, match=r"worst-case results of different protocols .* n_iterations 5 vs 10"
    ):
        report(root, tmp_path / "out")
    report(root, tmp_path / "out", methods=["UACER"])  # the seed is per run: not a difference

    (root / "Pendulum" / "QARL" / "seed_0" / "worst_case.json").unlink()
    record = RobustnessRecord.empty(GRID, 1, False, 0, protocol="reference").append(
        5, 100, np.ones((2, 2, 1)), 0.1
    )
    record.save(root / "Pendulum" / "QARL" / "seed_0" / "robustness.npz")
    with pytest.raises(
        ValueError,
        match=r"robustness records of different protocols .* differ in protocol 'reference' vs 'physical'",
    ):
        report(root, tmp_path / "out")
    record = RobustnessRecord.empty(GRID, 1, False, 0, episode_seeds="per_sweep").append(
        5, 100, np.ones((2, 2, 1)), 0.1
    )
    record.save(root / "Pendulum" / "QARL" / "seed_0" / "robustness.npz")
    with pytest.raises(ValueError, match=r"differ in episode_seeds 'per_sweep' vs 'fixed'"):
        report(root, tmp_path / "out")


def test_the_report_refuses_records_of_one_task_over_different_grids(tmp_path):
    root = tmp_path / "runs"
    other = RobustnessGrid("mass", (0.5, 2.0), "length", (0.5, 1.5))

    def run_over(grid: RobustnessGrid, task: str, method: str) -> None:
        folder = root / task / method / "seed_0"
        RobustnessRecord.empty(grid, 1, False, 0).append(5, 100, np.ones((2, 2, 1)), 0.1).save(
            folder / "robustness.npz"
        )
        (folder / "config.json").write_text(json.dumps({"method": method, "seed": 0}))

    run_over(GRID, "Pendulum", "UACER")
    run_over(other, "CartpoleSwingupSparse", "UACER")
    run_over(other, "CartpoleSwingupSparse", "QARL")
    report(root, tmp_path / "out")  # each task over one grid: another task's may differ
    run_over(other, "Pendulum", "QARL")
    with pytest.raises(
        ValueError,
        match=r"robustness records of different protocols cannot share one table: \S*Pendulum/QARL/seed_0 "
        r"and \S*Pendulum/UACER/seed_0 differ in grid .*2\.0.* vs .*1\.5",
    ):
        report(root, tmp_path / "out")


def test_a_record_keeps_its_perturbation_protocol(tmp_path):
    record = RobustnessRecord.empty(GRID, 1, False, 0, protocol="reference").append(
        5, 100, np.ones((2, 2, 1)), 0.1
    )
    record.save(tmp_path / "r.npz")
    loaded = load_robustness_record(tmp_path / "r.npz")
    assert loaded.protocol == "reference" and loaded.same_protocol(record)
    assert not loaded.same_protocol(RobustnessRecord.empty(GRID, 1, False, 0))


def test_a_seed_with_a_non_finite_robustness_number_is_left_out_of_the_stability_alone(tmp_path):
    _run(tmp_path / "runs", "Pendulum", "SAC", 0, [10.0, float("nan"), 9.0])
    _run(tmp_path / "runs", "Pendulum", "SAC", 1, [10.0, 5.0, 5.0])  # one decrease: 50%
    result = report(tmp_path / "runs", tmp_path / "out")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())["Pendulum"]["SAC"]
    assert summary["stability"]["mean"] == 50.0 and summary["stability"]["n"] == 1
    assert summary["final_robustness"]["n"] == 2
    assert any("seed_0: a robustness number is not finite" in note for note in result.notes)


def test_spread_std_reports_the_seeds_standard_deviation(runs_dir, tmp_path):
    out = tmp_path / "out"
    report(runs_dir, out, spread="std")
    # UACER's final robustness: seeds 9 and 5, mean 7, sample std 2 sqrt(2)
    assert "| UACER | — | <u>7.000 ± 2.828</u> |" in (out / "robustness.md").read_text()
    assert "sample standard deviation" in (out / "report.md").read_text().splitlines()[2]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["Pendulum"]["UACER"]["final_robustness"] == {"mean": 7.0, "sem": 2.0, "n": 2}
    with pytest.raises(ValueError, match=r"spread must be one of 'se', 'std', got 'var'"):
        report(runs_dir, out, spread="var")


def test_the_command_line_takes_the_spread(runs_dir, tmp_path):
    from sb3_uacer.report import main

    main([str(runs_dir), "-o", str(tmp_path / "out"), "--spread", "std"])
    assert "<u>7.000 ± 2.828</u>" in (tmp_path / "out" / "robustness.md").read_text()


def test_final_numbers_come_from_the_same_seeds_and_tasks_keep_the_papers_order(tmp_path):
    root = tmp_path / "runs"
    _run(root, "HopperHop", "RARL", 0, [10.0, 20.0], worst_case=5.0)
    _run(root, "HopperHop", "RARL", 1, [10.0], worst_case=1000.0)  # stopped early: not a final protagonist
    _run(root, "WalkerRun", "RARL", 0, [10.0, 30.0], worst_case=7.0)
    _run(root, "WalkerRun", "RARL", 1, [10.0, float("nan")], worst_case=9.0)
    result = report(root, tmp_path / "out")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["HopperHop"]["RARL"]["worst_case_return"] == {"mean": 5.0, "sem": None, "n": 1}
    assert summary["WalkerRun"]["RARL"]["final_robustness"]["n"] == 1
    assert summary["WalkerRun"]["RARL"]["worst_case_return"]["n"] == 1
    assert any(
        "seed_1's final robustness is not finite; left out of the final" in note for note in result.notes
    )
    for table in ("robustness", "stability", "worst_case"):  # Table II's order, not the alphabet's
        assert (tmp_path / "out" / f"{table}.md").read_text().splitlines()[
            0
        ] == "| Method | WalkerRun | HopperHop |"


def test_seed_folders_with_leading_zeros_are_not_counted_twice(tmp_path):
    """``seed_01`` beside ``seed_1`` would be seed 1 twice (n = 3 instead of 2, a wrong mean)."""
    root = tmp_path / "runs"
    _run(root, "Pendulum", "SAC", 0, [4.0])
    _run(root, "Pendulum", "SAC", 1, [6.0])
    _run(root, "Pendulum", "SAC", 1, [100.0])
    (root / "Pendulum" / "SAC" / "seed_1").rename(root / "Pendulum" / "SAC" / "seed_01")
    _run(root, "Pendulum", "SAC", 1, [6.0])
    result = report(root, tmp_path / "out")
    assert (tmp_path / "out" / "robustness.md").read_text().splitlines()[2] == "| SAC | **5.000 ± 1.000** |"
    assert (
        f"{root / 'Pendulum' / 'SAC' / 'seed_01'}: not a seed_<n> folder (n without leading zeros); ignored"
        in (result.notes)
    )


def test_a_boolean_worst_case_return_is_not_a_number(tmp_path):
    root = tmp_path / "runs"
    _run(root, "Pendulum", "SAC", 0, [4.0], True)
    result = report(root, tmp_path / "out")
    assert f"{root / 'Pendulum' / 'SAC' / 'seed_0' / 'worst_case.json'}: no finite mean_return; ignored" in (
        result.notes
    )
    assert not (tmp_path / "out" / "worst_case.md").exists()


def test_a_record_whose_robustness_is_not_its_returns_mean_is_refused(tmp_path):
    """The table reads ``robustness``, the heat map ``returns``: a record where they disagree is not read."""
    path = tmp_path / "runs" / "Pendulum" / "SAC" / "seed_0" / "robustness.npz"
    _run(tmp_path / "runs", "Pendulum", "SAC", 0, [4.0, 5.0])
    with np.load(path) as stored:
        arrays = dict(stored)
    arrays["robustness"] = arrays["robustness"] + np.array([0.0, 100.0])
    np.savez(path, **arrays)
    with pytest.raises(
        ValueError, match=r"robustness.npz: its robustness numbers are not the means of its returns$"
    ):
        load_robustness_record(path)
    result = report(tmp_path / "runs", tmp_path / "out")
    assert any(
        "robustness.npz: unreadable (" in note and "not the means of its returns" in note
        for note in result.notes
    )


def test_final_numbers_of_different_lengths_are_noted(tmp_path):
    """All of SAC's seeds stopped at iteration 10 of 15: its final number is beside QARL's iteration 15."""
    root = tmp_path / "runs"
    for seed in (0, 1):
        _run(root, "Pendulum", "SAC", seed, [4.0, 5.0], config={"n_iterations": 15})
        _run(root, "Pendulum", "QARL", seed, [4.0, 5.0, 6.0], config={"n_iterations": 15})
    notes = report(root, tmp_path / "out").notes
    assert (
        "Pendulum: the methods' final evaluations lie at different points (QARL 15, SAC 10): their final "
        "robustness and worst case compare protagonists trained for different lengths"
    ) in notes
    assert (
        "Pendulum/SAC: the final evaluation is at iteration 10, the runs' config asks for 15 (stopped early, "
        "or still running)"
    ) in notes
    assert not any(note.startswith("Pendulum/QARL: the final evaluation") for note in notes)


def test_methods_without_runs_are_refused_before_anything_is_written(runs_dir, tmp_path):
    with pytest.raises(
        ValueError, match=r"^methods 'UACR': no runs in .*runs \(its methods: QARL, UACER, UACER-K2\)$"
    ):
        report(runs_dir, tmp_path / "out", methods=["UACER", "UACR"])
    assert not (tmp_path / "out").exists()


def test_an_interrupted_report_leaves_every_previous_file_whole(runs_dir, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    out = tmp_path / "out"
    report(runs_dir, out)
    before = {path.name: path.read_bytes() for path in out.iterdir()}

    def killed_while_saving(self, file, *args, **kwargs):
        file.write(b"\x89PNG half an image")
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", killed_while_saving)
    with pytest.raises(KeyboardInterrupt):
        report(runs_dir, out)
    assert {path.name: path.read_bytes() for path in out.iterdir()} == before  # no torn or temporary file


def test_a_rerun_removes_the_tables_and_figures_of_results_that_are_gone(runs_dir, tmp_path):
    out = tmp_path / "out"
    report(runs_dir, out)
    (out / "notes.txt").write_text("mine")
    for seed in (0, 1):
        (runs_dir / "Pendulum" / "UACER" / f"seed_{seed}" / "worst_case.json").unlink()
    (runs_dir / "Pendulum" / "QARL" / "seed_0" / "worst_case.json").unlink()
    result = report(runs_dir, out)
    assert not (out / "worst_case.md").exists() and not (out / "worst_case.tex").exists()
    assert {path.name for path in out.iterdir()} == {path.name for path in result.files} | {"notes.txt"}
    text = (out / "report.md").read_text()
    assert "- worst_case.md: from an earlier report, removed" in text
    assert "- worst_case.tex: from an earlier report, removed" in text


def test_a_worst_case_of_an_earlier_protagonist_is_left_out(runs_dir, tmp_path):
    import zipfile

    folder = runs_dir / "Pendulum" / "QARL" / "seed_0"
    with zipfile.ZipFile(folder / "protagonist.zip", "w") as archive:
        archive.writestr("policy.pth", b"iteration 2")
    members = [
        [info.filename, info.CRC, info.file_size]
        for info in zipfile.ZipFile(folder / "protagonist.zip").infolist()
    ]
    worst_case = json.loads((folder / "worst_case.json").read_text())
    (folder / "worst_case.json").write_text(json.dumps({**worst_case, "protagonist_zip_members": members}))
    runs, notes = load_runs(runs_dir)
    assert [run.worst_case_return for run in runs if run.path == folder] == [50.0]
    with zipfile.ZipFile(folder / "protagonist.zip", "w") as archive:  # the run trained on (resumed)
        archive.writestr("policy.pth", b"iteration 3")
    runs, notes = load_runs(runs_dir)
    assert [run.worst_case_return for run in runs if run.path == folder] == [None]
    assert f"{folder / 'worst_case.json'}: measured on an earlier protagonist.zip than the run's" in " ".join(
        notes
    )

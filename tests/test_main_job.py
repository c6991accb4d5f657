"""The README's main job: UACER on QARL on Pendulum, robustness evaluation, report in one folder."""

import json
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import pytest
import yaml

import sb3_uacer.__main__
from sb3_uacer import UACERSAC
from sb3_uacer.__main__ import QUICKSTART_CONFIG, main
from sb3_uacer.evaluation import load_robustness_record


def test_main_job_trains_evaluates_and_reports(tmp_path: Path, capsys) -> None:
    assert main(["--iterations", "2", "--out", str(tmp_path)]) == 0
    assert yaml.safe_load((tmp_path / "config.yml").read_text()) == QUICKSTART_CONFIG
    run = tmp_path / "runs" / "Pendulum" / "qarl_uacer" / "seed_0"
    record = load_robustness_record(run / "robustness.npz")
    assert record.iterations.tolist() == [2] and record.returns.shape == (1, 11, 11, 1)
    assert json.loads((run / "config.json").read_text())["config"]["method"] == "qarl"
    protagonist = UACERSAC.load(run / "protagonist.zip")
    assert protagonist.critic.n_critics == 3 and protagonist.num_timesteps == 2 * 200
    for name in ["report.md", "heatmaps_Pendulum.png", "curves_Pendulum.png", "robustness.md"]:
        assert (tmp_path / "report" / name).stat().st_size > 0
    assert f"everything is in {tmp_path}" in capsys.readouterr().out
    assert main(["video", str(run), "--max-steps", "3", "--width", "64", "--height", "48"]) == 0
    assert f"wrote {run / 'video.mp4'}: 4 frames at 20 fps" in capsys.readouterr().out  # README's video
    done = subprocess.run(
        [*console_script(), "-n", "1", "--out", str(tmp_path)], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-2000:]  # the installed script exits 0 on success
    assert "replacing the previous quick-start run" in done.stdout  # a second run replaces the first
    assert load_robustness_record(run / "robustness.npz").iterations.tolist() == [1]


def console_script() -> list[str]:
    """The installed ``sb3-uacer`` script, or what it runs (``sys.exit(main())``) where it is not installed."""
    (entry,) = entry_points(group="console_scripts", name="sb3-uacer")
    assert entry.value == "sb3_uacer.__main__:main"
    script = Path(sys.executable).parent / "sb3-uacer"
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-c", "import sys; from sb3_uacer.__main__ import main; sys.exit(main())"]


def test_a_failed_main_job_keeps_the_previous_run(tmp_path: Path, monkeypatch) -> None:
    run = tmp_path / "runs" / "Pendulum" / "qarl_uacer" / "seed_0"
    run.mkdir(parents=True)
    (run / "robustness.npz").write_text("the previous run's")

    def killed(config, task, seed, n_iterations, log_folder, device):
        (run / "logs").mkdir(parents=True)  # a new run that got as far as its logs
        raise KeyboardInterrupt

    monkeypatch.setattr(sb3_uacer.__main__.experiment, "train", killed)
    with pytest.raises(KeyboardInterrupt):
        main(["-n", "1", "--out", str(tmp_path)])
    assert sorted(path.name for path in run.iterdir()) == ["robustness.npz"]
    assert (run / "robustness.npz").read_text() == "the previous run's"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["config.yml", "runs"]

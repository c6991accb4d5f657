"""Packaging: the wheel's contents, the shipped configs found from any folder, optional dependencies.

The core-only install itself (a venv with the wheel and no extras) is a step of ``.ci/run``; these
tests check the pieces it relies on in the development environment.
"""

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import tomllib

import sb3_uacer
from sb3_uacer import config_files, experiment
from sb3_uacer.envs import RobustnessGrid
from sb3_uacer.evaluation import RobustnessRecord
from sb3_uacer.evaluation.report import report

ROOT = Path(sb3_uacer.__file__).parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_package_of_the_tree_is_listed_in_pyproject() -> None:
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    in_tree = {
        ".".join(folder.relative_to(ROOT).parts)
        for folder in (ROOT / "sb3_uacer").rglob("*")
        if folder.is_dir() and any(folder.glob("*.py"))
    } | {"sb3_uacer"}
    assert in_tree - listed == set(), "add these to [tool.setuptools] packages"
    assert listed - in_tree == {"sb3_uacer.zoo_configs"}
    assert PYPROJECT["tool"]["setuptools"]["package-dir"] == {"sb3_uacer.zoo_configs": "zoo_configs"}


def test_the_wheel_ships_the_configs_and_py_typed(tmp_path: Path) -> None:
    source = tmp_path / "source"  # a copy: the build writes build/ and *.egg-info into its source folder
    shutil.copytree(
        ROOT,
        source,
        ignore=shutil.ignore_patterns(".git", "build", "*.egg-info", "__pycache__", "logs", "runs"),
    )
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            tmp_path,
            source,
        ],
        check=True,
    )
    (wheel,) = tmp_path.glob("sb3_uacer-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    configs = {f"sb3_uacer/{path.relative_to(ROOT)}" for path in (ROOT / "zoo_configs").rglob("*.yml")}
    assert configs and configs <= names
    assert {"sb3_uacer/py.typed", "sb3_uacer/common/__init__.py", "sb3_uacer/config_files.py"} <= names
    assert any(name.endswith(".dist-info/licenses/LICENSE") or name.endswith("LICENSE") for name in names)


def test_find_config_takes_a_file_that_exists_else_the_shipped_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    shipped = ROOT / "zoo_configs" / "adversarial" / "qarl_uacer.yml"
    assert config_files.find_config("zoo_configs/adversarial/qarl_uacer.yml") == shipped
    assert config_files.find_config("adversarial/qarl_uacer.yml") == shipped
    assert config_files.find_config("zoo_configs/missing.yml") == Path("zoo_configs/missing.yml")
    local = tmp_path / "zoo_configs" / "adversarial" / "qarl_uacer.yml"
    local.parent.mkdir(parents=True)
    local.write_text("Pendulum: {method: rarl}\n")
    assert config_files.find_config("zoo_configs/adversarial/qarl_uacer.yml") == Path(
        "zoo_configs/adversarial/qarl_uacer.yml"
    )
    assert experiment.load_config("zoo_configs/adversarial/qarl_uacer.yml", "Pendulum")["method"] == "rarl"
    monkeypatch.chdir(tmp_path / "zoo_configs")
    entry = experiment.load_config("zoo_configs/adversarial/qarl_uacer.yml", "Pendulum")
    assert entry["method"] == "qarl" and entry["label"] == "qarl_uacer"


def test_an_installed_package_finds_its_own_copy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A wheel puts the configs in sb3_uacer/zoo_configs/, beside config_files.py."""
    package = tmp_path / "site-packages" / "sb3_uacer"
    (package / "zoo_configs" / "adversarial").mkdir(parents=True)
    (package / "zoo_configs" / "adversarial" / "rarl.yml").write_text("{}\n")
    monkeypatch.setattr(config_files, "__file__", str(package / "config_files.py"))
    monkeypatch.chdir(tmp_path)
    assert config_files.shipped_configs() == package / "zoo_configs"
    assert (
        config_files.find_config("zoo_configs/adversarial/rarl.yml")
        == package / "zoo_configs/adversarial/rarl.yml"
    )


ZOO_MODULES = (
    "sb3_uacer.zoo",
    "sb3_uacer.zoo.registration",
    "sb3_uacer.zoo.hyperparams_opt",
    "sb3_uacer.zoo.__main__",
)


def _block(monkeypatch: pytest.MonkeyPatch, dependency: str, *modules: str) -> None:
    """Make ``dependency`` (and its submodules) unimportable and ``modules`` importable afresh."""
    for name in [name for name in sys.modules if name == dependency or name.startswith(f"{dependency}.")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, dependency, None)
    for name in modules:
        monkeypatch.delitem(sys.modules, name, raising=False)


@pytest.mark.parametrize(
    ("dependency", "module", "extra"),
    [
        ("dm_control", "sb3_uacer.envs.dm_control_env", "dm-control"),
        ("mujoco", "sb3_uacer.envs.gym_mujoco_env", "mujoco"),
        ("matplotlib", "sb3_uacer.evaluation.figures", "plots"),
        ("optuna", "sb3_uacer.zoo.hyperparams_opt", "zoo"),
        ("rl_zoo3", "sb3_uacer.zoo.__main__", "zoo"),
    ],
)
def test_a_missing_optional_dependency_names_its_extra(
    monkeypatch: pytest.MonkeyPatch, dependency: str, module: str, extra: str
) -> None:
    _block(monkeypatch, dependency, module, *ZOO_MODULES)
    with pytest.raises(
        ModuleNotFoundError, match=rf"need {dependency}, .*pip install 'sb3-uacer\[{extra}\]'"
    ):
        __import__(module)


def test_the_command_line_and_pendulum_videos_need_no_mujoco(monkeypatch: pytest.MonkeyPatch) -> None:
    _block(monkeypatch, "mujoco", "sb3_uacer.evaluation.video", "sb3_uacer.video", "sb3_uacer.__main__")
    monkeypatch.delitem(sys.modules, "sb3_uacer.envs.mujoco_base", raising=False)
    import sb3_uacer.__main__  # noqa: F401
    from sb3_uacer.envs import make_shared_env
    from sb3_uacer.evaluation.video import PendulumFrames, frame_renderer

    assert isinstance(frame_renderer(make_shared_env("Pendulum"), 32, 32), PendulumFrames)


def test_the_zoo_registration_without_shimmy_names_the_zoo_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    _block(monkeypatch, "shimmy", *ZOO_MODULES)
    from sb3_uacer.zoo.registration import register

    with pytest.raises(ModuleNotFoundError, match=r"need shimmy, .*pip install 'sb3-uacer\[zoo\]'"):
        register()


def test_the_report_writes_its_tables_without_matplotlib(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    grid = RobustnessGrid("mass", (0.5, 1.5), "length", (0.5, 1.5))
    record = RobustnessRecord.empty(grid, 1, False, 0)
    for index, value in enumerate([10.0, 8.0]):
        record = record.append(5 * (index + 1), 100 * (index + 1), np.full((2, 2, 1), value), 0.1)
    folder = tmp_path / "runs" / "Pendulum" / "UACER" / "seed_0"
    record.save(folder / "robustness.npz")
    (folder / "config.json").write_text(json.dumps({"method": "UACER", "task": "Pendulum", "seed": 0}))
    _block(monkeypatch, "matplotlib", "sb3_uacer.evaluation.figures")
    result = report(tmp_path / "runs", tmp_path / "out")
    names = {path.name for path in result.files}
    assert {"stability.md", "robustness.md", "summary.json", "report.md"} <= names
    assert not any(name.endswith((".png", ".pdf")) for name in names)
    assert any("pip install 'sb3-uacer[plots]'" in note for note in result.notes)
    assert "pip install 'sb3-uacer[plots]'" in (tmp_path / "out" / "report.md").read_text()


def test_the_trainer_logs_tensorboard_only_where_it_is_installed() -> None:
    probe = (
        "import sys; sys.modules['tensorboard'] = None\n"
        "from sb3_uacer.adversarial.trainer import DEFAULT_LOG_FORMATS\n"
        "print(DEFAULT_LOG_FORMATS)"
    )
    blocked = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert blocked.stdout.strip() == "('csv',)"
    from sb3_uacer.adversarial.trainer import DEFAULT_LOG_FORMATS

    assert DEFAULT_LOG_FORMATS == ("csv", "tensorboard")  # the dev extra installs tensorboard

"""Files that a resume, the report or a sweep reads: whole after a failed write, with the umask's modes."""

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from sb3_uacer.common import files
from sb3_uacer.envs import RobustnessGrid
from sb3_uacer.evaluation import RobustnessRecord


def umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_an_atomic_write_has_a_plain_files_mode_and_clears_what_a_killed_write_left(tmp_path: Path) -> None:
    (tmp_path / ".config.json.abc.tmp").write_text("left by a kill")
    files.write_atomic(tmp_path / "config.json", '{"a": 1}')
    assert (tmp_path / "config.json").read_text() == '{"a": 1}'
    assert mode(tmp_path / "config.json") == 0o666 & ~umask()  # tempfile alone gives 0600
    assert [path.name for path in tmp_path.iterdir()] == ["config.json"]


def test_a_failed_atomic_write_keeps_the_previous_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    files.write_atomic(tmp_path / "worst_case.json", "before")

    def killed(*args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(files.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        files.write_atomic(tmp_path / "worst_case.json", "after")
    assert (tmp_path / "worst_case.json").read_text() == "before"
    assert [path.name for path in tmp_path.iterdir()] == ["worst_case.json"]


def test_records_are_readable_by_whoever_reads_the_folder(tmp_path: Path) -> None:
    record = RobustnessRecord.empty(RobustnessGrid("mass", (1.0,), "length", (1.0,)), 1, False, 0)
    record.append(1, 10, np.zeros((1, 1, 1)), 0.1).save(tmp_path / "robustness.npz")
    assert mode(tmp_path / "robustness.npz") == 0o666 & ~umask()

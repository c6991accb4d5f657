"""keep_freed_memory: glibc keeps an ensemble step's large blocks between steps; who sets it, who may not."""

import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

import sb3_uacer.__main__ as cli
from sb3_uacer import sweep
from sb3_uacer.common import allocator

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"
MiB = 2**20

ENSEMBLE_PASSES = """
import resource, sys
import torch as th
from sb3_uacer.common.allocator import keep_freed_memory
from sb3_uacer.common.torch_layers import EnsembleMLP
th.set_num_threads(1)
applied = keep_freed_memory() if sys.argv[1] == "keep" else False
net, x = EnsembleMLP(5, 4, [256] * 3), th.randn(256, 4)  # K = 5, 3 x 256, batch 256: 1.3 MB per hidden layer
for _ in range(20):
    net(x).sum().backward()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(30):  # the setting's few faults are one-off re-faults, glibc's defaults fault on every pass
    net(x).sum().backward()
print(applied, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def page_faults(mode: str) -> tuple[bool, int]:
    """(applied, minor page faults) of 30 forward and backward passes of a K = 5 ensemble, in a fresh process."""
    settings = {*allocator.USER_SETTINGS, allocator.OPT_OUT}
    env = {name: value for name, value in os.environ.items() if name not in settings}
    out = subprocess.run(
        [sys.executable, "-c", ENSEMBLE_PASSES, mode], capture_output=True, text=True, check=True, env=env
    ).stdout.split()
    return out[0] == "True", int(out[1])


@pytest.mark.skipif(not GLIBC, reason="a glibc setting")
def test_it_removes_most_page_faults_of_ensemble_passes() -> None:
    applied, kept = page_faults("keep")
    assert applied
    # glibc's defaults give the 1.3 MB blocks back to the OS on every pass: on the 2-core AMD EPYC
    # (family 25 model 1) 4,355-22,880 faults in 8 processes on 2026-12-24 (7,392-25,440 in 16 in an
    # earlier session), against 0-960 with the setting (benchmarks/throughput.md, glibc section; with
    # 10 passes the two came within 3.4x). Where a process's heap happens to be laid out so that
    # nothing is trimmed, the defaults fault little too (320 once in CI), so the defaults get up to
    # three processes.
    default = 0
    for _ in range(3):
        default = max(default, page_faults("default")[1])
        if default > 3000:
            break
    assert default > 3000
    assert kept * 4 < default


@pytest.fixture
def mallopt_calls(monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, int]]:
    calls: list[tuple[int, int]] = []
    monkeypatch.setattr(
        allocator, "_mallopt", lambda parameter, value: calls.append((parameter, value)) or True
    )
    for name in (*allocator.USER_SETTINGS, allocator.OPT_OUT):
        monkeypatch.delenv(name, raising=False)
    return calls


def test_it_sets_the_mmap_and_trim_thresholds_and_the_top_pad_on_glibc(mallopt_calls: list) -> None:
    assert allocator.keep_freed_memory() is GLIBC
    assert mallopt_calls == ([(-3, 32 * MiB), (-1, 64 * MiB), (-2, 64 * MiB)] if GLIBC else [])


@pytest.mark.parametrize(
    ("variable", "value"),
    [
        ("SB3_UACER_MALLOC", "default"),
        ("MALLOC_TRIM_THRESHOLD_", "131072"),
        ("GLIBC_TUNABLES", "glibc.malloc.mmap_threshold=65536"),
    ],
)
def test_the_users_own_choice_stands(
    mallopt_calls: list, monkeypatch: pytest.MonkeyPatch, variable: str, value: str
) -> None:
    monkeypatch.setenv(variable, value)
    assert allocator.keep_freed_memory() is False
    assert mallopt_calls == []


def test_an_unknown_choice_is_refused(mallopt_calls: list, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SB3_UACER_MALLOC", "off")
    with pytest.raises(ValueError, match="SB3_UACER_MALLOC must be 'keep' or 'default', got 'off'"):
        allocator.keep_freed_memory()
    assert mallopt_calls == []


def test_the_command_line_and_each_sweep_run_set_it(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    called: list[str] = []
    for module in (cli, sweep):
        monkeypatch.setattr(module, "tune_process", lambda name=module.__name__: called.append(name))
    monkeypatch.setattr(cli, "_train_command", lambda args: called.append("train") or 0)
    assert cli.main(["train", "--config", "c.yml", "--env", "Pendulum"]) == 0
    monkeypatch.setattr(sweep, "plan", lambda run: ("skip", 0))
    run = sweep.Run(Path("c.yml"), "Pendulum", 0, 1, (), tmp_path, tmp_path / "Pendulum" / "c" / "seed_0")
    assert sweep.train_run(run, threads=1) is None
    assert called == ["sb3_uacer.__main__", "train", "sb3_uacer.sweep"]


def test_the_command_line_names_a_bad_choice(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("SB3_UACER_MALLOC", "off")
    with pytest.raises(SystemExit) as stopped:
        cli.main(["report", "no-such-folder"])
    assert stopped.value.code == 2
    assert "error: SB3_UACER_MALLOC must be 'keep' or 'default', got 'off'" in capsys.readouterr().err


def test_tune_process_keeps_freed_memory_and_turns_off_torchs_distribution_checks(
    mallopt_calls: list, monkeypatch: pytest.MonkeyPatch
) -> None:
    import torch
    from torch.distributions import Distribution, Normal

    from sb3_uacer.common.process import tune_process

    monkeypatch.setattr(Distribution, "_validate_args", True)  # restored after the test
    with pytest.raises(ValueError, match="Expected parameter loc"):
        Normal(torch.tensor([float("nan")]), torch.tensor([1.0]))
    tune_process()
    assert len(mallopt_calls) == (3 if GLIBC else 0)
    assert Normal(torch.tensor([float("nan")]), torch.tensor([1.0])).loc.isnan().all()  # no check

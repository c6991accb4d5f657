"""``python -m sb3_uacer``: one parser with a sub-command per job, one spelling per thing, the zoo's aliases."""

from pathlib import Path

import pytest

from sb3_uacer.__main__ import build_parser, main


def parse(*argv: str):
    return build_parser().parse_args(list(argv))


def test_help_lists_the_commands(capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["-h"])
    assert stopped.value.code == 0
    out = capsys.readouterr().out
    for command in ("train", "worst-case", "report", "sweep", "video"):
        assert f"    {command} " in out


def test_an_unknown_command_says_so(capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["trian", "--config", "x.yml"])
    assert stopped.value.code == 2
    assert (
        "invalid choice: 'trian' (choose from 'train', 'worst-case', 'report', 'sweep', 'video')"
        in capsys.readouterr().err
    )


def test_no_command_is_the_quick_start() -> None:
    args = parse()
    assert (args.command, args.n_iterations, args.out) == (None, 20, Path("runs/quickstart"))
    assert parse("--iterations", "3").n_iterations == 3 == parse("-n", "3").n_iterations


@pytest.mark.parametrize("flag", ["-n", "--n-iterations", "-M", "--iterations"])
def test_worst_case_iterations_have_the_common_name_and_the_old_ones(flag: str) -> None:
    args = parse("worst-case", "runs/x", flag, "3")
    assert (args.command, args.run_dir, args.n_iterations) == ("worst-case", Path("runs/x"), 3)
    assert parse("worst-case", "runs/x").n_iterations == 10


def test_train_takes_the_zoos_spellings() -> None:
    zoo = parse(
        "train", "-conf", "c.yml", "--env", "sb3_uacer/WalkerRun-v0", "-f", "out", "--seed", "3",
        "-n", "4", "--num-threads", "2", "-params", "protagonist.learning_rate:1e-3", "label:x",
    )  # fmt: skip
    ours = parse(
        "train", "--config", "c.yml", "--env", "sb3_uacer/WalkerRun-v0", "--log-folder", "out", "--seed", "3",
        "--n-iterations", "4", "--threads", "2", "--params", "protagonist.learning_rate:1e-3", "label:x",
    )  # fmt: skip
    assert vars(zoo) | {"parser": None} == vars(ours) | {"parser": None}
    assert (zoo.config, zoo.log_folder, zoo.seed, zoo.n_iterations, zoo.threads) == (
        Path("c.yml"),
        "out",
        3,
        4,
        2,
    )
    assert zoo.params == ["protagonist.learning_rate:1e-3", "label:x"]
    assert parse("train", "--conf-file", "c.yml", "--env", "Pendulum", "--hyperparams", "a:1").params == [
        "a:1"
    ]


def test_train_refuses_the_zoos_random_seed(capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["train", "--config", "c.yml", "--env", "Pendulum", "--seed", "-1"])
    assert stopped.value.code == 2
    assert "--seed must be >= 0, got -1" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["-n", "0"], "-n/--n-iterations/--iterations"),
        (["--threads", "two"], "--threads"),
        (["train", "--config", "c.yml", "--env", "Pendulum", "-n", "-2"], "-n/--n-iterations"),
        (["train", "--config", "c.yml", "--env", "Pendulum", "--threads", "0"], "--threads/--num-threads"),
        (["worst-case", "runs/x", "-M", "0"], "-n/--n-iterations/-M/--iterations"),
        (["worst-case", "runs/x", "--episodes-per-iteration", "0"], "--episodes-per-iteration"),
        (["worst-case", "runs/x", "--eval-episodes", "1.5"], "--eval-episodes"),
    ],
)
def test_counts_below_one_are_refused_with_the_flag(argv: list[str], flag: str, capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        parse(*argv)
    assert stopped.value.code == 2
    assert f"argument {flag}: must be an integer >= 1, got {argv[-1]!r}" in capsys.readouterr().err


def test_train_help_says_where_the_zoo_flags_differ(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["train", "-h"])
    out = " ".join(capsys.readouterr().out.split())
    assert "the zoo's -n counts timesteps" in out and "not learning_rate:1e-3" in out
    assert "sb3_uacer/WalkerRun-v0" in out and "as the zoo's -conf" in out


@pytest.mark.parametrize(
    ("argv", "flag", "message"),
    [
        (["worst-case", "runs/x", "--seed", "-1"], "--seed", "must be an integer >= 0, got '-1'"),
        (["--seed", "x"], "--seed", "must be an integer >= 0, got 'x'"),
        (["--device", "bogus"], "--device", "must be 'auto' or a torch device such as 'cpu', 'cuda' or"),
        (["train", "--config", "c.yml", "--env", "Pendulum", "--device", "gpu"], "--device", "got 'gpu'"),
        (["worst-case", "runs/x", "--device", "cpu:x"], "--device", "got 'cpu:x'"),
    ],
)
def test_seeds_and_devices_are_refused_at_parsing(argv: list[str], flag: str, message: str, capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        parse(*argv)
    assert stopped.value.code == 2
    err = " ".join(capsys.readouterr().err.split())
    assert f"argument {flag}: " in err and message in err


def test_worst_case_of_a_folder_that_is_not_a_finished_run_says_so(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as stopped:
        main(["worst-case", str(tmp_path / "nope")])
    assert stopped.value.code == 2
    assert (
        "config.json not found: RUN_DIR must be a run folder written by training" in capsys.readouterr().err
    )
    (tmp_path / "config.json").write_text('{"config": {"algo": "uacer_sac"}, "task": "Pendulum", "seed": 0}')
    with pytest.raises(SystemExit) as stopped:
        main(["worst-case", str(tmp_path)])
    assert stopped.value.code == 2
    assert "protagonist.zip not found: the run has not finished" in capsys.readouterr().err

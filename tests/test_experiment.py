"""Adversarial runs from the YAML configs: the CLI end to end, config errors, every config builds."""

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch

from sb3_uacer import experiment
from sb3_uacer.adversarial import AdversarialTrainer, MixedNEActor, PreconditionedSGLD
from sb3_uacer.common.aggregation import make_aggregation
from sb3_uacer.envs import TASKS
from sb3_uacer.evaluation import load_robustness_record
from sb3_uacer.evaluation.worst_case import PAPER_ADVERSARY

CONFIGS = sorted(p for p in Path("zoo_configs/adversarial").glob("*.yml") if not p.stem.startswith("study"))
TINY = [
    "env_kwargs:{horizon: 30}",
    "evaluation.every_iterations:1",
    "protagonist.learning_starts:20",
    "adversary.learning_starts:20",
    "protagonist.policy_kwargs:{net_arch: [8], n_critics: 2}",
    "adversary.policy_kwargs:{net_arch: [8], n_critics: 2}",
]


def cli(*args: str) -> str:
    done = subprocess.run(
        [sys.executable, "-m", "sb3_uacer", *args], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_train_resume_worst_case_and_report(tmp_path: Path) -> None:
    config = "zoo_configs/adversarial/rarl_uacer.yml"
    logs = tmp_path / "logs"
    common = [
        "--config",
        config,
        "--env",
        "Pendulum",
        "--seed",
        "1",
        "--log-folder",
        str(logs),
        "-params",
        *TINY,
    ]
    out = cli("train", *common, "-n", "2")
    run = logs / "Pendulum" / "rarl_uacer" / "seed_1"
    assert f"run folder: {run}" in out
    cli("train", *common, "-n", "4", "--resume")
    assert load_robustness_record(run / "robustness.npz").iterations.tolist() == [1, 2, 3, 4]
    meta = json.loads((run / "config.json").read_text())
    assert meta["method"] == "rarl_uacer" and meta["n_critics"] == 2 and meta["config"]["n_iterations"] == 4
    assert len((run / "command.txt").read_text().splitlines()) == 2
    last = run / "checkpoint" / (run / "checkpoint" / "LATEST").read_text()
    for agent in ("protagonist", "adversary"):  # the last checkpoint's files, not a second copy
        assert os.path.samefile(run / f"{agent}.zip", last / f"{agent}.zip")
    assert (run / "logs" / "protagonist" / "progress.csv").is_file()

    cli("worst-case", str(run), "-M", "1", "--episodes-per-iteration", "1", "--eval-episodes", "2")
    written = json.loads((run / "worst_case.json").read_text())
    assert written["n_episodes"] == 2
    attacked = [
        [info.filename, info.CRC, info.file_size]
        for info in zipfile.ZipFile(run / "protagonist.zip").infolist()
    ]
    assert sorted(written["protagonist_zip_members"]) == sorted(
        attacked
    )  # the report checks it is still the run's
    assert written["protocol"] == {
        "attacker": "sb3_uacer.uacer_sac.uacer_sac:UACERSAC",
        "attacker_settings": json.loads(json.dumps(PAPER_ADVERSARY)),
        "n_iterations": 1,
        "episodes_per_iteration": 1,
        "n_eval_episodes": 2,
        "deterministic": False,
        "seed": 1,
    }
    cli("worst-case", str(run), "-M", "1", "--episodes-per-iteration", "1", "--eval-episodes", "2",
        "--adversary", "run", "--deterministic", "--seed", "7", "--device", "cpu")  # fmt: skip
    protocol = json.loads((run / "worst_case.json").read_text())["protocol"]
    assert protocol["attacker"] == "sb3_uacer.uacer_sac.uacer_sac:UACERSAC" and protocol["seed"] == 7
    assert protocol["attacker_settings"] == meta["config"]["adversary"] and protocol["deterministic"] is True
    cli("report", str(logs), "-o", str(tmp_path / "report"))
    assert (tmp_path / "report" / "stability.md").is_file()
    assert (tmp_path / "report" / "heatmaps_Pendulum.png").stat().st_size > 0


def test_a_second_run_in_the_same_folder_needs_resume(tmp_path: Path) -> None:
    config = "zoo_configs/adversarial/sac.yml"
    trainer, _ = experiment.train(
        config, "Pendulum", n_iterations=1, log_folder=tmp_path, params=TINY, progress_bar=False
    )
    csv_files = [
        output.file for output in trainer.protagonist.logger.output_formats if hasattr(output, "file")
    ]
    assert csv_files and all(handle.closed for handle in csv_files)  # train() closes the run's logs
    with pytest.raises(experiment.ConfigError, match="already holds a run: pass --resume"):
        experiment.train(config, "Pendulum", n_iterations=1, log_folder=tmp_path, params=TINY)
    with pytest.raises(experiment.ConfigError, match="--resume: no checkpoint in"):
        experiment.train(config, "Pendulum", seed=5, log_folder=tmp_path, params=TINY, resume=True)
    with pytest.raises(
        experiment.ConfigError, match=r"\[Pendulum\] evaluation: .* holds evaluations of another"
    ):
        experiment.train(
            config, "Pendulum", log_folder=tmp_path, params=[*TINY, "evaluation.n_envs:2"], resume=True
        )
    shutil.rmtree(tmp_path / "Pendulum" / "sac" / "seed_0" / "checkpoint")  # as a run killed before it
    with pytest.raises(experiment.ConfigError, match="already holds a run: pass --resume"):
        experiment.train(config, "Pendulum", n_iterations=1, log_folder=tmp_path, params=TINY)
    assert (tmp_path / "Pendulum" / "sac" / "seed_0" / "robustness.npz").is_file()  # its record stays


def _tree(folder: Path) -> dict[str, tuple[bytes, int]]:
    """Every file below ``folder`` (the lock files beside the runs included): its bytes and time."""
    return {
        str(path.relative_to(folder)): (path.read_bytes(), path.stat().st_mtime_ns)
        for path in sorted(folder.rglob("*"))
        if path.is_file()
    }


def test_a_resume_with_other_settings_is_refused_and_writes_nothing(tmp_path: Path) -> None:
    config = "zoo_configs/adversarial/sac.yml"
    experiment.train(config, "Pendulum", n_iterations=1, log_folder=tmp_path, params=TINY, progress_bar=False)
    written = _tree(tmp_path)
    changed = [*TINY, "protagonist.learning_rate:0.5", "env_kwargs:{horizon: 40}"]
    with pytest.raises(
        experiment.ConfigError,
        match=r"--resume: .*sac.yml \[Pendulum\] differs from the run's own config \(.*config.json\): "
        r"env_kwargs.horizon: 30 -> 40; protagonist.learning_rate: 0.001 -> 0.5\. Resume with the run's "
        r"settings \(--params key:value sets one; only n_iterations, checkpoint_every, log_formats may change\)",
    ):
        experiment.train(config, "Pendulum", n_iterations=2, log_folder=tmp_path, params=changed, resume=True)
    assert _tree(tmp_path) == written


def test_changed_settings_leave_out_the_budget_and_the_defaults_older_runs_did_not_write() -> None:
    saved = {
        "method": "rarl",
        "n_iterations": 5,
        "protagonist": {"gamma": 0.9, "policy_kwargs": {"n_critics": 5}},
    }
    same = {**saved, "n_iterations": 10, "checkpoint_every": 1, "source": "elsewhere.yml", "evaluation": {}}
    assert experiment.changed_settings(saved, same) == []
    other = {
        "method": "rarl",
        "checkpoint_every": 3,
        "protagonist": {"policy_kwargs": {"n_critics": 3}},
        "seed": 1,
    }
    assert experiment.changed_settings(saved, other) == [
        "protagonist.gamma: 0.9 -> '(not set)'",
        "protagonist.policy_kwargs.n_critics: 5 -> 3",
        "seed: '(not set)' -> 1",
    ]


def test_a_run_from_before_an_option_resumes_with_the_value_it_ran_with(tmp_path: Path) -> None:
    config = "zoo_configs/adversarial/cat_uacer.yml"
    params = [*TINY, "episodes_per_agent:1"]
    experiment.train(
        config, "Pendulum", n_iterations=1, log_folder=tmp_path, params=params, progress_bar=False
    )
    run = tmp_path / "Pendulum" / "cat_uacer" / "seed_0"
    # what a version before CAT's density option wrote: no density in config.json or the checkpoint
    meta = json.loads((run / "config.json").read_text())
    assert meta["config"]["method_kwargs"].pop("density") == "reference"
    (run / "config.json").write_text(json.dumps(meta))
    checkpoint = run / "checkpoint" / (run / "checkpoint" / "LATEST").read_text().strip() / "trainer.json"
    state = json.loads(checkpoint.read_text())
    del state["method_state"]["density"]
    checkpoint.write_text(json.dumps(state))
    with pytest.raises(experiment.ConfigError, match=r"method_kwargs.density: 'squashed' -> 'reference'\."):
        experiment.train(config, "Pendulum", n_iterations=2, log_folder=tmp_path, params=params, resume=True)
    trainer, _ = experiment.train(
        config,
        "Pendulum",
        n_iterations=2,
        log_folder=tmp_path,
        params=[*params, "method_kwargs.density:squashed"],
        resume=True,
        progress_bar=False,
    )
    assert trainer.iteration == 2
    assert trainer.method.density == "squashed"
    assert json.loads((run / "config.json").read_text())["config"]["method_kwargs"]["density"] == "squashed"


def test_changed_settings_take_a_missing_method_option_as_the_value_older_runs_used() -> None:
    saved = {"method": "mixedne-ld", "method_kwargs": {"delta": 0.1}}
    assert experiment.changed_settings(saved, {**saved, "method_kwargs": {"delta": 0.1}}) == []
    reference = {**saved, "method_kwargs": {"delta": 0.1, "target_mix": "reference"}}
    assert experiment.changed_settings(saved, reference) == [
        "method_kwargs.target_mix: 'adversary' -> 'reference'"
    ]
    adversary = {**saved, "method_kwargs": {"delta": 0.1, "target_mix": "adversary"}}
    assert experiment.changed_settings(saved, adversary) == []
    assert experiment.changed_settings({**saved, "method": "rarl"}, reference) == [
        "method: 'rarl' -> 'mixedne-ld'",
        "method_kwargs.target_mix: '(not set)' -> 'reference'",
    ]


def test_a_run_whose_agents_cannot_be_built_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(experiment.ConfigError, match="bad protagonist settings: unknown aggregation 'bogus'"):
        experiment.train(
            "zoo_configs/adversarial/sac.yml",
            "Pendulum",
            log_folder=tmp_path,
            params=["protagonist.aggregation:bogus"],
        )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("path", "params", "message"),
    [
        (
            "rarl.yml",
            ["method_kwargs:{x: 1}"],
            r"rarl.yml \[Pendulum\] method_kwargs: unknown key 'x'; allowed for method 'rarl': none",
        ),
        (
            "qarl_uacer.yml",
            ["method_kwargs.teacher_kwargs:{rate: -1}"],
            r"qarl_uacer.yml \[Pendulum\] method_kwargs: teacher_kwargs: rate=-1 must be a finite number > 0",
        ),
        (
            "qarl_uacer.yml",
            ["adversary.ent_coef:auto"],
            r"qarl_uacer.yml \[Pendulum\]: QARL's adversary takes its entropy temperature from the "
            r"observation: adversary.ent_coef must be 'observation', got 'auto'",
        ),
    ],
)
def test_bad_method_settings_are_refused_before_anything_is_written(
    tmp_path: Path, path: str, params: list[str], message: str
) -> None:
    with pytest.raises(experiment.ConfigError, match=message):
        experiment.train(f"zoo_configs/adversarial/{path}", "Pendulum", log_folder=tmp_path, params=params)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("label", ["../../../escaped", "", ".", "..", ".hidden", "a/b", "a\\b"])
def test_a_label_that_is_not_a_folder_name_is_refused(tmp_path: Path, label: str) -> None:
    with pytest.raises(
        experiment.ConfigError,
        match=r"sac.yml \[Pendulum\]: label must be a folder name \(not empty, no '/' or '\\', not starting "
        rf"with '.'\), got {re.escape(repr(label))}$",
    ):
        experiment.train(
            "zoo_configs/adversarial/sac.yml",
            "Pendulum",
            log_folder=tmp_path / "logs",
            params=[f"label:{label!r}"],
        )
    assert list(tmp_path.iterdir()) == []


def test_a_family_that_cannot_name_a_file_is_refused(tmp_path: Path) -> None:
    """The report names the K-analysis figure after the family (``k_analysis_<task>_<family>.png``)."""
    with pytest.raises(
        experiment.ConfigError,
        match=r"sac.yml \[Pendulum\]: family must be usable in a file name \(not empty, no '/' or '\\', not "
        r"starting with '.'\), got 'UACER/K'$",
    ):
        experiment.train(
            "zoo_configs/adversarial/sac.yml",
            "Pendulum",
            log_folder=tmp_path / "logs",
            params=["family:'UACER/K'"],
        )
    assert list(tmp_path.iterdir()) == []


def test_a_seed_that_cannot_name_a_folder_is_refused() -> None:
    config = experiment.load_config("zoo_configs/adversarial/sac.yml", "Pendulum")
    with pytest.raises(
        experiment.ConfigError,
        match=r"seed must be an integer >= 0 \(it names the run's folder: seed_<n>\), got -1",
    ):
        experiment.run_folder("logs", "Pendulum", config, -1)


def test_the_evaluation_runs_n_envs_episodes_in_lockstep_and_checkpoint_every_spaces_checkpoints(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    saved: list[int] = []
    save = AdversarialTrainer.save
    monkeypatch.setattr(
        AdversarialTrainer, "save", lambda self, *a, **k: saved.append(self.iteration) or save(self, *a, **k)
    )
    params = [*TINY, "evaluation.n_envs:3", "checkpoint_every:2"]
    experiment.train(
        "zoo_configs/adversarial/sac.yml", "Pendulum", n_iterations=3, log_folder=tmp_path, params=params
    )
    assert saved == [2, 3]  # every 2 iterations, and after the last
    run = tmp_path / "Pendulum" / "sac" / "seed_0"
    assert load_robustness_record(run / "robustness.npz").n_envs == 3
    experiment.train(
        "zoo_configs/adversarial/sac.yml",
        "Pendulum",
        n_iterations=6,
        log_folder=tmp_path,
        params=params,
        resume=True,
    )
    assert saved == [2, 3, 4, 6]  # the resumed run keeps the config's spacing


@pytest.mark.parametrize(
    ("params", "message"),
    [
        (
            ["n_iteration:3"],
            r"\[Pendulum\]: unknown key 'n_iteration'; allowed: adversary, adversary_first, algo",
        ),
        (["n_iterations:many"], r"\[Pendulum\]: n_iterations must be int, got 'many'"),
        (["n_iterations:true"], r"n_iterations must be int, got True"),
        (["method:qarl9"], r"unknown method 'qarl9'; allowed: (.+, )?mixedne-ld, qarl, rarl, sac"),
        (["algo:td3"], r"unknown algo 'td3'; allowed: sac, uacer_sac"),
        (
            ["evaluation.every:2"],
            r"evaluation: unknown key 'every'; allowed: deterministic, episode_seeds, every_iterations",
        ),
        (
            ["protagonist.learnin_rate:0.1"],
            r"\[Pendulum\] protagonist: unknown key 'learnin_rate'; allowed \(arguments of UACERSAC\): "
            r"action_noise, actor_learning_starts,",
        ),
        (["adversary.seed:3"], r"\[Pendulum\] adversary: unknown key 'seed'; allowed"),
        (
            ["protagonist.policy_kwargs.n_critic:3"],
            r"\[Pendulum\] protagonist.policy_kwargs: unknown key 'n_critic'; allowed: activation_fn, "
            r"actor_class,",
        ),
        (
            ["method_kwargs:{x: 1}"],
            r"\[Pendulum\] method_kwargs: unknown key 'x'; allowed for method 'rarl': none",
        ),
        (
            ["method:qarl", "method_kwargs:{seed: s}"],
            r"\[Pendulum\] method_kwargs: seed must be an integer >= 0, got 's'",
        ),
        (
            ["protagonist.learning_rate:fast"],
            r"\[Pendulum\]: protagonist.learning_rate must be a number, got 'fast'",
        ),
        (["adversary.batch_size:'64'"], r"adversary.batch_size must be a number, got '64'"),
        (["nocolon"], r"-params: expected key:value, got 'nocolon'"),
        (["n_iterations.every:3"], r"-params: n_iterations in 'n_iterations.every' is not a mapping"),
        (["checkpoint_every:0"], r"\[Pendulum\]: checkpoint_every must be >= 1, got 0"),
        (["episodes_per_agent:0"], r"\[Pendulum\]: episodes_per_agent must be >= 1, got 0"),
        (["evaluation.n_envs:0"], r"\[Pendulum\] evaluation: n_envs must be >= 1, got 0"),
        (
            ["env_kwargs:{horizon:30}"],
            r"-params: env_kwargs: '\{horizon:30\}' reads as the key 'horizon:30' with no value: YAML needs a "
            r"space after the colon \(horizon: 30\)",
        ),
        (
            ["env_kwargs:{horizon: 0}"],
            r"\[Pendulum\]: env_kwargs \{'horizon': 0\}: Pendulum: horizon must be an integer >= 1",
        ),
        (["env_kwargs:{bodies: [pole]}"], r"\[Pendulum\]: env_kwargs .*unexpected keyword argument 'bodies'"),
        (["evaluation.n_eval_episodes:-1"], r"\[Pendulum\] evaluation: n_eval_episodes must be >= 1, got -1"),
        (
            ["log_formats:[csv, tb]"],
            r"\[Pendulum\]: log_formats must list formats of csv, tensorboard, json, log, stdout, got 'tb'",
        ),
        (["log_formats:csv"], r"\[Pendulum\]: log_formats must be list, got 'csv'"),
    ],
)
def test_config_errors_name_the_file_the_key_and_the_allowed_values(params: list[str], message: str) -> None:
    path = "zoo_configs/adversarial/rarl_uacer.yml"
    with pytest.raises(experiment.ConfigError, match=message) as error:
        experiment.build_trainer(experiment.load_config(path, "Pendulum", params), "Pendulum")
    assert str(error.value).startswith("-params: ") or path in str(
        error.value
    )  # a -params error names -params


def test_a_run_logs_in_the_configs_formats_and_a_resume_may_change_them(tmp_path: Path) -> None:
    config = "zoo_configs/adversarial/sac.yml"
    params = [*TINY, "log_formats:[csv]"]
    experiment.train(
        config, "Pendulum", n_iterations=1, log_folder=tmp_path, params=params, progress_bar=False
    )
    logs = tmp_path / "Pendulum" / "sac" / "seed_0" / "logs" / "protagonist"
    assert sorted(path.name for path in logs.iterdir()) == ["progress.csv"]  # no TensorBoard events
    more = [*TINY, "log_formats:[csv, json]"]
    experiment.train(config, "Pendulum", n_iterations=2, log_folder=tmp_path, params=more, resume=True)
    assert (logs / "progress_resumed_1.json").is_file()


def test_a_key_glued_to_its_value_in_a_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "glued.yml"
    path.write_text("Pendulum:\n  method: rarl\n  protagonist: {policy_kwargs: {n_critics:3}}\n")
    with pytest.raises(
        experiment.ConfigError, match=r"glued.yml \[Pendulum\] reads as the key 'n_critics:3'"
    ):
        experiment.load_config(path, "Pendulum")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("Pendulum: {method: rarl", r"bad.yml: cannot read the config: while parsing a flow mapping"),
        ("- Pendulum\n- rarl\n", r"bad.yml: expected a mapping of task names to settings, got list"),
        ("Pendulum: {n_iterations: 3}\n", r"bad.yml \[Pendulum\]: missing key 'method'; allowed: cat, "),
        (
            "Pendulum: [1, 2]\n",
            r"bad.yml \[Pendulum\]: expected a mapping of settings \(method, algo, ...\), got list$",
        ),
        (
            "Pendulum:\n",
            r"bad.yml \[Pendulum\]: expected a mapping of settings \(method, algo, ...\), got NoneType$",
        ),
    ],
)
def test_a_config_file_that_is_not_a_config_is_named_with_what_is_wrong(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "bad.yml"
    path.write_text(text)
    with pytest.raises(experiment.ConfigError, match=message):
        experiment.load_config(path, "Pendulum")


def test_unknown_or_missing_task() -> None:
    with pytest.raises(experiment.ConfigError, match="unknown task 'walker'; tasks: CartpoleSwingupSparse"):
        experiment.load_config("zoo_configs/adversarial/rarl.yml", "walker")
    with pytest.raises(
        experiment.ConfigError, match="no entry for task 'Hopper'; the file has CartpoleSwingupSparse"
    ):
        experiment.load_config("zoo_configs/adversarial/rarl.yml", "Hopper")


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_every_config_builds_its_trainer_for_every_task(path: Path) -> None:
    import yaml

    tasks = [key for key in yaml.safe_load(path.read_text()) if key in TASKS]
    assert {"CartpoleSwingupSparse", "WalkerRun", "HopperHop", "CheetahRun", "Pendulum"} <= set(tasks)
    for task in tasks:
        config = experiment.load_config(
            path, task, ["protagonist.buffer_size:1000", "adversary.buffer_size:1000"]
        )
        trainer = experiment.build_trainer(config, task, device="cpu")
        assert trainer.method.name == config["method"]
        assert (trainer.adversary is None) == (config["method"] in ("sac", "mixedne-ld", "cat"))
        if config["method"] == "mixedne-ld":
            assert isinstance(trainer.protagonist.actor, MixedNEActor)
            assert isinstance(trainer.protagonist.actor.optimizer.inner, PreconditionedSGLD)
            assert trainer.protagonist.actor.optimizer.defaults["noise_time_scale"] == 1.5
        if config["method"] == "qarl":
            assert trainer.adversary.temperature_from_observation
            assert (
                trainer.protagonist.observation_space.shape[0] == trainer.adversary.observation_space.shape[0]
            )
        if task != "Pendulum":
            assert trainer.n_iterations == 200 and trainer.episodes_per_agent == 5
            # the paper's actor lr; MixedNE-LD's SGLD actors take the reference code's 3e-4
            actor_lr = 3e-4 if config["method"] == "mixedne-ld" else 1e-4
            assert trainer.protagonist.actor.optimizer.param_groups[0]["lr"] == pytest.approx(actor_lr)
            assert trainer.protagonist.qf_lr_schedule(1.0) == pytest.approx(3e-4)
            assert (
                trainer.protagonist.learning_starts == 3000
                and trainer.protagonist.actor_learning_starts == 5000
            )
            assert trainer.protagonist.policy.net_arch == [256, 256, 256]
            uacer = path.stem.endswith("uacer")
            assert trainer.protagonist.critic.n_critics == (5 if uacer else 2)


def test_params_values_are_python_literals_as_in_the_zoo() -> None:
    params = [
        "protagonist.learning_rate:1e-3",
        "adversary.learning_rate:2.5E-4",
        "protagonist.policy_kwargs:{'net_arch': [8], 'n_critics': 2}",
        "adversary.policy_kwargs:{net_arch: [8], n_critics: 2}",  # YAML flow syntax, as before
        "protagonist.aggregation:pessimism-dec",  # a bare word is a string
        "protagonist.aggregation_kwargs:{}",
        "protagonist.tau:.01",
        "label:'mine'",
        "adversary_first:False",
    ]
    config = experiment.load_config("zoo_configs/adversarial/rarl_uacer.yml", "Pendulum", params)
    assert config["protagonist"]["learning_rate"] == 1e-3 and config["adversary"]["learning_rate"] == 2.5e-4
    assert config["label"] == "mine" and config["adversary_first"] is False
    trainer = experiment.build_trainer(config, "Pendulum", device="cpu")
    assert trainer.protagonist.lr_schedule(1.0) == pytest.approx(1e-3) and trainer.protagonist.tau == 0.01
    assert trainer.adversary.lr_schedule(1.0) == pytest.approx(2.5e-4)
    assert trainer.protagonist.critic.n_critics == 2 and trainer.adversary.policy.net_arch == [8]
    assert trainer.protagonist.aggregation == make_aggregation("pessimism-dec")


def test_policy_kwargs_in_the_zoos_string_form_are_read_not_evaluated(tmp_path: Path) -> None:
    path = tmp_path / "zoo.yml"
    path.write_text(
        "Pendulum:\n  method: rarl\n  protagonist:\n"
        '    policy_kwargs: "dict(net_arch=[8], n_critics=2, diversity=False, activation_fn=nn.Tanh)"\n'
        "  adversary:\n    policy_kwargs: \"{'net_arch': [8], 'optimizer_kwargs': dict(eps=1e-5)}\"\n"
    )
    params = [
        "protagonist.policy_kwargs.n_critics:3",  # a key of the file's string
        "adversary.policy_kwargs:dict(net_arch=[8], n_critics=2, diversity=False, activation_fn=th.nn.ELU)",
        "adversary.policy_kwargs.activation_fn:torch.nn.ELU",
    ]
    config = experiment.load_config(path, "Pendulum", params)
    assert config["protagonist"]["policy_kwargs"] == {
        "net_arch": [8],
        "n_critics": 3,
        "diversity": False,
        "activation_fn": "nn.Tanh",
    }
    assert config["adversary"]["policy_kwargs"]["activation_fn"] == "torch.nn.ELU"
    trainer = experiment.build_trainer(config, "Pendulum", device="cpu")
    assert trainer.protagonist.critic.n_critics == 3 and trainer.adversary.critic.n_critics == 2
    assert isinstance(trainer.protagonist.actor.latent_pi[1], torch.nn.Tanh)
    assert isinstance(trainer.adversary.actor.latent_pi[1], torch.nn.ELU)
    config = experiment.load_config(path, "Pendulum", ["adversary.policy_kwargs.n_critics:2"])
    assert config["adversary"]["policy_kwargs"] == {
        "net_arch": [8],
        "optimizer_kwargs": {"eps": 1e-5},
        "n_critics": 2,
    }


ZOO_VALUES = (
    r"allowed: literals \(numbers, strings, lists, True, None, ...\), dict\(key=value, ...\) or \{...\}"
)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (
            "dict(net_arch=__import__('os').system('x'))",
            r"protagonist.policy_kwargs.net_arch: \"__import__\('os'\).system\('x'\)\" is not allowed; "
            + ZOO_VALUES,
        ),
        (
            "dict(optimizer_class=RMSpropTFLike)",
            r"protagonist.policy_kwargs.optimizer_class: 'RMSpropTFLike' is not",
        ),
        (
            "dict(activation_fn=nn.Tanh())",
            r"protagonist.policy_kwargs.activation_fn: 'nn.Tanh\(\)' is not allowed",
        ),
        ("dict(**other)", r"protagonist.policy_kwargs: 'dict\(\*\*other\)' is not allowed"),
        (
            "dict(net_arch=[8]",
            r"protagonist.policy_kwargs: cannot read 'dict\(net_arch=\[8\]': '\(' was never closed",
        ),
        (
            "fast",
            r"protagonist.policy_kwargs must be a mapping, or the zoo's string of one "
            r"\('dict\(key=value, ...\)' or '\{...\}'\), got 'fast'",
        ),
        ("[8]", r"protagonist.policy_kwargs must be a mapping, or the zoo's string of one .*got \[8\]"),
    ],
)
def test_a_policy_kwargs_string_with_more_than_literals_is_refused(value: str, message: str) -> None:
    with pytest.raises(experiment.ConfigError, match=rf"rarl.yml \[Pendulum\]: {message}"):
        experiment.load_config(
            "zoo_configs/adversarial/rarl.yml", "Pendulum", [f"protagonist.policy_kwargs:{value}"]
        )


@pytest.mark.parametrize(
    "spelling", ["nn.functional.relu", "torch.nn.functional", "nn.init", "np.tanh", "Tanh", "3"]
)
def test_an_activation_fn_that_is_no_torch_nn_module_class_is_refused(spelling: str) -> None:
    with pytest.raises(
        experiment.ConfigError,
        match=r"rarl.yml \[Pendulum\]: protagonist.policy_kwargs.activation_fn must be nn.X, th.nn.X or "
        r"torch.nn.X with X a torch.nn.Module class \(nn.ReLU, nn.Tanh, ...\), got ",
    ):
        experiment.load_config(
            "zoo_configs/adversarial/rarl.yml",
            "Pendulum",
            [f"protagonist.policy_kwargs.activation_fn:{spelling}"],
        )


def test_params_of_one_agent_leave_the_other_alone() -> None:
    path = "zoo_configs/adversarial/rarl_uacer.yml"  # its agents are one YAML anchor
    config = experiment.load_config(
        path, "Pendulum", ["adversary.learning_rate:0.5", "adversary.policy_kwargs.n_critics:4"]
    )
    assert (
        config["adversary"]["learning_rate"] == 0.5 and config["adversary"]["policy_kwargs"]["n_critics"] == 4
    )
    assert (
        config["protagonist"]["learning_rate"] == 1e-3
        and config["protagonist"]["policy_kwargs"]["n_critics"] == 3
    )


def test_a_params_value_that_cannot_be_read_names_its_key() -> None:
    with pytest.raises(
        experiment.ConfigError,
        match=r"-params: protagonist.policy_kwargs: cannot read '\{net_arch: \[8\}' as a Python literal or as YAML",
    ):
        experiment.load_config(
            "zoo_configs/adversarial/rarl.yml", "Pendulum", ["protagonist.policy_kwargs:{net_arch: [8}"]
        )


def test_dm_control_style_task_names_and_registered_ids() -> None:
    assert experiment.task_name("sb3_uacer/WalkerRun-v0") == "WalkerRun"
    assert experiment.task_name("sb3_uacer/HopperHop-Protagonist-v0") == "HopperHop"
    assert (
        experiment.load_config("zoo_configs/adversarial/rarl.yml", "sb3_uacer/Pendulum-v0")["n_iterations"]
        == 20
    )
    assert experiment.task_name("walker-run") == "WalkerRun"
    assert experiment.task_name("cartpole-swingup_sparse") == "CartpoleSwingupSparse"
    assert experiment.task_name("pendulum") == "Pendulum"
    assert experiment.load_config("zoo_configs/adversarial/rarl.yml", "hopper-hop")["n_iterations"] == 200


def test_a_qarl_run_evaluates_with_temperature_zero(tmp_path: Path) -> None:
    trainer, run = experiment.train(
        "zoo_configs/adversarial/qarl_uacer.yml",
        "Pendulum",
        n_iterations=2,
        log_folder=tmp_path,
        params=TINY,
        progress_bar=False,
    )
    assert trainer.method.teacher.num_records == 4  # (1 adversary + 1 protagonist episode) x 2 iterations
    record = load_robustness_record(run / "robustness.npz")
    assert record.iterations.tolist() == [1, 2]
    eval_env = trainer.callbacks[0].eval_env
    assert eval_env.unwrapped.shared_env.temperature == 0.0


ABLATIONS = sorted(Path("zoo_configs/adversarial/ablations").glob("*.yml"))
EXPECTED_ABLATION = {  # file stem: (K, aggregation, diversity); K None: qarl_uacer.yml's for the task
    "wo_ensemble": (2, "tdu", True),
    "wo_tdu": (None, "min", True),
    "wo_diversity": (None, "tdu", False),
    "beta_zero": (None, "mean", True),
    "beta_one": (None, "constant", True),
    "beta_linear": (None, "linear", True),
    "pessimism_dec": (None, "pessimism-dec", True),
    "pessimism_inc": (None, "pessimism-inc", True),
    "pessimism_min": (None, "pessimism-min", True),
}  # the K analysis is qarl_uacer.yml with a variant per K: benchmarks/study_paper_k.yml
ABLATED = {"aggregation", "aggregation_kwargs", "n_critics", "diversity"}  # what an ablation may change


def test_the_ablation_files_are_the_papers() -> None:
    assert {path.stem for path in ABLATIONS} == set(EXPECTED_ABLATION)


def _agent_settings(config: dict) -> dict:
    """A config's agent settings with the policy's flattened into them (``n_critics``, ...)."""
    agents = {}
    for agent in ("protagonist", "adversary"):
        settings = {key: value for key, value in config[agent].items() if key != "policy_kwargs"}
        agents[agent] = {**settings, **config[agent].get("policy_kwargs", {})}
    return agents


@pytest.mark.parametrize("path", ABLATIONS, ids=lambda p: p.stem)
def test_every_ablation_builds_what_it_names(path: Path) -> None:
    import yaml

    from sb3_uacer.common.aggregation import make_aggregation

    k, aggregation, diversity = EXPECTED_ABLATION[path.stem]
    tasks = [key for key in yaml.safe_load(path.read_text()) if key in TASKS]
    assert len(tasks) == 6
    small = ["protagonist.buffer_size:100", "adversary.buffer_size:100"]
    for task in tasks:
        config = experiment.load_config(path, task, small)
        assert config["method"] == "qarl" and config["label"] == f"qarl_uacer_{path.stem}"
        uacer = experiment.load_config("zoo_configs/adversarial/qarl_uacer.yml", task, small)
        ablated, base = _agent_settings(config), _agent_settings(uacer)
        for agent in ablated:  # a single-variable ablation: the rest is UACER's, on every task
            changed = {
                key
                for key in ablated[agent].keys() | base[agent].keys()
                if ablated[agent].get(key) != base[agent].get(key)
            }
            assert changed <= ABLATED, (task, agent, changed - ABLATED)
        trainer = experiment.build_trainer(config, task, device="cpu")
        for model in (trainer.protagonist, trainer.adversary):
            expected_k = base["protagonist"]["n_critics"] if k is None else k
            assert model.critic.n_critics == expected_k and model.policy.diversity == diversity
            assert model.aggregation == make_aggregation(
                aggregation, **config["protagonist"].get("aggregation_kwargs", {})
            )


def test_the_worst_case_adversary_has_the_runs_adversary_settings_and_a_learned_temperature() -> None:
    from sb3_uacer.envs import AdversaryView

    config = experiment.load_config("zoo_configs/adversarial/qarl.yml", "Pendulum")
    assert config["adversary"]["ent_coef"] == "observation"
    adversary = experiment.worst_case_adversary(config, seed=3)(
        AdversaryView(experiment.task_env("Pendulum", config))
    )
    assert adversary.policy.net_arch == [64, 64] and adversary.critic.n_critics == 2
    assert adversary.learning_rate == pytest.approx(1e-3) and adversary.log_ent_coef is not None
    assert not adversary.temperature_from_observation and adversary.seed == 20_003
    recorded = experiment.worst_case_adversary_settings(config)  # what worst_case.json says it was
    assert recorded == {**config["adversary"], "ent_coef": "auto"} and adversary.ent_coef == "auto"


def test_per_sweep_episode_seeds_come_from_the_runs_seed(tmp_path: Path) -> None:
    config = "zoo_configs/adversarial/sac.yml"
    for seed, params in ((3, ["evaluation.episode_seeds:per_sweep"]), (4, [])):
        experiment.train(
            config,
            "Pendulum",
            seed,
            n_iterations=1,
            log_folder=tmp_path,
            params=[*TINY, *params],
            progress_bar=False,
        )
    per_sweep = load_robustness_record(tmp_path / "Pendulum" / "sac" / "seed_3" / "robustness.npz")
    fixed = load_robustness_record(tmp_path / "Pendulum" / "sac" / "seed_4" / "robustness.npz")
    assert (per_sweep.episode_seeds, per_sweep.seed) == ("per_sweep", 3)
    assert (fixed.episode_seeds, fixed.seed) == ("fixed", 0)  # every run's sweeps: the same episodes
    with pytest.raises(
        experiment.ConfigError, match=r"evaluation: episode_seeds must be one of 'fixed', 'per_sweep'"
    ):
        experiment.train(
            config, "Pendulum", 5, log_folder=tmp_path, params=[*TINY, "evaluation.episode_seeds:x"]
        )


@pytest.mark.parametrize("hard_links", [True, False])
def test_a_final_model_is_written_whole_or_not_at_all(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, hard_links: bool
) -> None:
    """A kill while the final models are linked (or, without hard links, saved) must not leave a zip
    that marks the run finished."""

    save = experiment.ALGOS["uacer_sac"].save

    def killed_while_saving(model: object, path: Path, **kwargs: object) -> None:
        if Path(path).parent.name == "checkpoint" or "checkpoint-" in str(path):
            return save(model, path, **kwargs)  # the checkpoints of the run
        Path(path).write_bytes(b"PK")  # a final model, torn
        raise KeyboardInterrupt

    def no_hard_links(source: object, link: object) -> None:
        raise OSError(1, "Operation not permitted")

    def killed_while_publishing(temporary: Path, path: Path) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(experiment.ALGOS["uacer_sac"], "save", killed_while_saving)
    if hard_links:
        monkeypatch.setattr(experiment, "publish", killed_while_publishing)
    else:
        monkeypatch.setattr(experiment.os, "link", no_hard_links)
    with pytest.raises(KeyboardInterrupt):
        experiment.train(
            "zoo_configs/adversarial/sac.yml", "Pendulum", n_iterations=1, log_folder=tmp_path, params=TINY
        )
    folder = tmp_path / "Pendulum" / "sac" / "seed_0"
    assert not (folder / "protagonist.zip").exists()
    assert (folder / ".protagonist.partial.zip").exists()  # what the resume replaces


def test_the_config_documentation_names_every_key() -> None:
    documented = experiment.__doc__
    assert all(f"\n    {key}: " in documented for key in experiment.KEYS), set(experiment.KEYS)
    assert all(f"{key}: " in documented or f"{key}=" in documented for key in experiment.EVALUATION_KEYS)

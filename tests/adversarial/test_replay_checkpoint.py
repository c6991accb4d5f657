"""Incremental replay-buffer checkpoints: segments rebuild buffers bit for bit, resumes stay exact."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib import TQC
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.her import HerReplayBuffer

from sb3_uacer import UACERSAC, AdversarialTrainer
from sb3_uacer.adversarial import CheckpointEveryIterations, IterationCallback
from sb3_uacer.adversarial import trainer as trainer_module
from sb3_uacer.common.replay_checkpoint import SEGMENTS, ReplayCheckpointer, manifest_name
from sb3_uacer.envs import AdversaryView, ProtagonistView, make_shared_env

SIZE = 50
HORIZON = 40
BOX = spaces.Box(-1.0, 1.0, (3,), np.float32)
ACTION = spaces.Box(-1.0, 1.0, (2,), np.float32)


def make_buffer(kind: str, size: int = SIZE) -> ReplayBuffer:
    if kind == "dict":
        observation = spaces.Dict({"state": BOX, "pixels": spaces.Box(0, 255, (2, 2), np.uint8)})
        return DictReplayBuffer(size, observation, ACTION, "cpu")
    if kind == "optimize_memory_usage":
        return ReplayBuffer(
            size, BOX, ACTION, "cpu", optimize_memory_usage=True, handle_timeout_termination=False
        )
    if kind == "two_envs":  # rows of 2 transitions: SB3 divides the size by n_envs
        return ReplayBuffer(2 * size, BOX, ACTION, "cpu", n_envs=2)
    return ReplayBuffer(size, BOX, ACTION, "cpu")


def add(buffer: ReplayBuffer, count: int, rng: np.random.Generator) -> None:
    n = buffer.n_envs

    def observation():
        if isinstance(buffer, DictReplayBuffer):
            return {
                "state": rng.standard_normal((n, 3)).astype(np.float32),
                "pixels": rng.integers(0, 256, (n, 2, 2), dtype=np.uint8),
            }
        return rng.standard_normal((n, 3)).astype(np.float32)

    for _ in range(count):
        done = rng.random(n) < 0.2
        infos = [{"TimeLimit.truncated": bool(t)} for t in rng.random(n) < 0.5]
        buffer.add(
            observation(), observation(), rng.uniform(-1, 1, (n, 2)), rng.standard_normal(n), done, infos
        )


def arrays(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    found = {}
    for attr, value in vars(buffer).items():
        if isinstance(value, dict):
            found.update({f"{attr}.{k}": a for k, a in value.items() if isinstance(a, np.ndarray)})
        elif isinstance(value, np.ndarray):
            found[attr] = value
    return found


def assert_same_buffer(a: ReplayBuffer, b: ReplayBuffer) -> None:
    assert (a.pos, a.full) == (b.pos, b.full)
    first, second = arrays(a), arrays(b)
    assert first.keys() == second.keys() and first
    for name, array in first.items():
        assert array.dtype == second[name].dtype and array.tobytes() == second[name].tobytes(), name


def checkpoint(
    checkpointer: ReplayCheckpointer, root: Path, buffer: ReplayBuffer, steps: int, index: int
) -> Path:
    """The trainer's protocol: write into a staging folder, rename it, point LATEST at it, publish."""
    staging = root / f".checkpoint-{index:06d}"
    staging.mkdir(parents=True)
    checkpointer.write("agent", buffer, steps, staging)
    final = root / staging.name[1:]
    staging.rename(final)
    (root / "LATEST").write_text(final.name)
    for old in root.glob("checkpoint-*"):
        if old != final:
            shutil.rmtree(old)
    checkpointer.published(final)
    return final


@pytest.mark.parametrize("kind", ["box", "dict", "optimize_memory_usage", "two_envs"])
def test_segments_rebuild_the_buffer_bit_for_bit(tmp_path: Path, kind: str) -> None:
    rng = np.random.default_rng(0)
    buffer, checkpointer = make_buffer(kind), ReplayCheckpointer("LATEST")
    extra = int(kind == "optimize_memory_usage")
    # 0: nothing new; 30 + 20 + 7: the ring wraps; 49 and 50: up to a whole ring; the 6 with a lagging count:
    # transitions stored outside the training loop, so the filled part is written whole
    batches = [7, 0, 20, 30, 49, 3, 50 - extra, 12, 6]
    lagging = {8}
    steps, written = 0, []
    for index, count in enumerate(batches):
        add(buffer, count, rng)
        steps += buffer.n_envs * (count - (index in lagging))
        folder = checkpoint(checkpointer, tmp_path, buffer, steps, index)
        manifest = json.loads((folder / manifest_name("agent")).read_text())
        new = [s for s in manifest["segments"] if s["file"].startswith(folder.name)]
        written.append(sum(s["stop"] - s["start"] for s in new))
        files = {file.name for file in (tmp_path / SEGMENTS / "agent").iterdir()}
        assert files == {s["file"] for s in manifest["segments"]}  # stale segments are deleted
        restored = make_buffer(kind)
        ReplayCheckpointer("LATEST").restore("agent", restored, folder)
        assert_same_buffer(buffer, restored)
    # rows written per checkpoint: the new ones (plus, with optimize_memory_usage, the row of the last
    # next-observation), not the filled part; after a lagging count the whole ring
    first = 7 + extra
    assert written == [first, 0, 20 + extra, 30 + extra, 49 + extra, 3 + extra, 50, 12 + extra, 50]


def test_unsupported_buffers_are_refused_by_name(tmp_path: Path) -> None:
    observation = spaces.Dict({"observation": BOX, "achieved_goal": BOX, "desired_goal": BOX})
    her = HerReplayBuffer(SIZE, observation, ACTION, env=None, device="cpu")
    checkpointer = ReplayCheckpointer("LATEST")
    with pytest.raises(ValueError, match=r"HerReplayBuffer is not supported .* save_replay_buffers=False"):
        checkpointer.write("agent", her, 0, tmp_path)

    class Prioritised(ReplayBuffer):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            self.priorities = np.ones(7)
            self.alpha = 0.6

    with pytest.raises(ValueError, match=r"Prioritised holds state .* does not store: priorities, alpha"):
        checkpointer.write("agent", Prioritised(SIZE, BOX, ACTION, "cpu"), 0, tmp_path)
    assert not list(tmp_path.iterdir())


def test_restore_checks_the_layout_and_the_version(tmp_path: Path) -> None:
    buffer = make_buffer("box")
    add(buffer, 5, np.random.default_rng(1))
    folder = checkpoint(ReplayCheckpointer("LATEST"), tmp_path, buffer, 5, 1)
    with pytest.raises(ValueError, match=r"does not match .* buffer_size: checkpoint 50, model 60"):
        ReplayCheckpointer("LATEST").restore("agent", make_buffer("box", size=60), folder)
    with pytest.raises(ValueError, match="into an empty buffer, got pos 5"):
        ReplayCheckpointer("LATEST").restore("agent", buffer, folder)
    (segment,) = (folder.parent / SEGMENTS / "agent").glob("*.npz")  # a torn or foreign segment file
    with np.load(segment) as stored:
        rows = {field: stored[field] for field in stored.files}
    np.savez(segment, **{**rows, "rewards": rows["rewards"][:-1]})
    with pytest.raises(
        ValueError, match=r"\.npz: rewards has shape \(4, 1\) and dtype float32, expected \(5, 1\)"
    ):
        ReplayCheckpointer("LATEST").restore("agent", make_buffer("box"), folder)
    np.savez(segment, **{field: value for field, value in rows.items() if field != "dones"})
    with pytest.raises(ValueError, match=r"\.npz holds \[.*\], expected \[.*'dones'"):
        ReplayCheckpointer("LATEST").restore("agent", make_buffer("box"), folder)
    path = folder / manifest_name("agent")
    path.write_text(path.read_text().replace('"version": 1', '"version": 7'))
    with pytest.raises(ValueError, match=r"format 'sb3_uacer.replay_buffer' version 7; this sb3_uacer reads"):
        ReplayCheckpointer("LATEST").restore("agent", make_buffer("box"), folder)


# --- the trainer -----------------------------------------------------------------------------------------


def _model(algo: type, view: type, seed: int, buffer_size: int, **kwargs):
    policy_kwargs = {"net_arch": [16]}
    if algo is UACERSAC:
        policy_kwargs["n_critics"] = 2
    if algo is TQC:
        policy_kwargs["n_quantiles"] = 5
    return algo(
        "MlpPolicy",
        view("Pendulum", horizon=HORIZON),
        learning_starts=30,
        batch_size=16,
        buffer_size=buffer_size,
        policy_kwargs=policy_kwargs,
        seed=seed,
        **kwargs,
    )


PAIRS = {
    "uacer-tqc": ((UACERSAC, {}), (TQC, {})),
    "sac_memory-uacer": (
        (SAC, {"optimize_memory_usage": True, "replay_buffer_kwargs": {"handle_timeout_termination": False}}),
        (UACERSAC, {}),
    ),
}


def _trainer(pair: str, buffer_size: int, **kwargs) -> AdversarialTrainer:
    (pro_algo, pro_kwargs), (adv_algo, adv_kwargs) = PAIRS[pair]
    protagonist = _model(pro_algo, ProtagonistView, 3, buffer_size, **pro_kwargs)
    adversary = _model(adv_algo, AdversaryView, 4, buffer_size, **adv_kwargs)
    return AdversarialTrainer(protagonist, adversary, n_iterations=4, episodes_per_agent=1, seed=3, **kwargs)


def _pendulum():
    return make_shared_env("Pendulum", horizon=HORIZON)


class StopAfter(IterationCallback):
    """Stops the run after iteration ``last``, as a run killed after that iteration's checkpoint."""

    def __init__(self, last: int) -> None:
        self.last = last

    def on_iteration_end(self, trainer, iteration):
        return iteration < self.last


def _assert_same_run(a: AdversarialTrainer, b: AdversarialTrainer) -> None:
    assert a.iteration == b.iteration
    for agent, model in a.models.items():
        other = b.models[agent]
        assert model.num_timesteps == other.num_timesteps
        for p, q in zip(model.policy.state_dict().values(), other.policy.state_dict().values(), strict=True):
            assert th.equal(p, q)
        assert_same_buffer(model.replay_buffer, other.replay_buffer)

    def returns(run: AdversarialTrainer) -> list[dict]:
        return [{key: value for key, value in h.items() if key != "seconds"} for h in run.history]

    assert returns(a) == returns(b)


@pytest.mark.parametrize("pair", list(PAIRS))
def test_resume_after_the_buffers_wrapped_is_exact(tmp_path: Path, pair: str) -> None:
    size = 60  # 40 transitions per agent and iteration: full from iteration 2 on
    straight = _trainer(pair, size)
    straight.learn()
    run = tmp_path / "run"
    first = _trainer(pair, size, callbacks=[CheckpointEveryIterations(str(run)), StopAfter(3)])
    first.learn()
    assert all(model.replay_buffer.full for model in first.models.values())
    resumed = AdversarialTrainer.load(run, env=_pendulum)
    for agent, model in first.models.items():  # the restored buffers are the saved ones, bit for bit
        assert_same_buffer(model.replay_buffer, resumed.models[agent].replay_buffer)
        assert resumed.models[agent].replay_buffer.buffer_size == size
    resumed.learn()
    _assert_same_run(resumed, straight)


def test_a_kill_between_writing_and_publishing_resumes_from_the_previous_checkpoint(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    straight = _trainer("uacer-tqc", 1000)
    straight.learn()
    real_replace = trainer_module.os.replace

    class KillAtThree(IterationCallback):
        def on_iteration_end(self, trainer, iteration):
            if iteration == 3:  # segments, models and trainer.json are written; LATEST is not replaced
                monkeypatch.setattr(trainer_module.os, "replace", kill_before_latest)
            return True

    def kill_before_latest(source, destination):
        if Path(destination).name == "LATEST":
            raise KeyboardInterrupt("killed before publishing")
        real_replace(source, destination)

    run = tmp_path / "run"
    first = _trainer("uacer-tqc", 1000, callbacks=[KillAtThree(), CheckpointEveryIterations(str(run))])
    with pytest.raises(KeyboardInterrupt, match="killed before publishing"):
        first.learn()
    monkeypatch.setattr(trainer_module.os, "replace", real_replace)
    assert (
        len(list(run.glob("checkpoint-*"))) == 2
    )  # the unpublished one is on disk, LATEST names iteration 2
    resumed = AdversarialTrainer.load(run, env=_pendulum, callbacks=[CheckpointEveryIterations(str(run))])
    assert resumed.iteration == 2
    assert resumed.protagonist.replay_buffer.pos == 2 * HORIZON
    resumed.learn()
    _assert_same_run(resumed, straight)
    # the next published checkpoint removed the unpublished one and its segments
    (final,) = run.glob("checkpoint-*")
    assert final.name == (run / "LATEST").read_text()
    for agent in ("protagonist", "adversary"):
        manifest = json.loads((final / manifest_name(agent)).read_text())
        files = {file.name for file in (run / SEGMENTS / agent).iterdir()}
        assert files == {segment["file"] for segment in manifest["segments"]}
        assert [(s["start"], s["stop"]) for s in manifest["segments"]] == [
            (0, 40),
            (40, 80),
            (80, 120),
            (120, 160),
        ]


def test_a_save_clears_what_a_killed_save_left_and_the_segments_no_checkpoint_names(tmp_path: Path) -> None:
    run = tmp_path / "run"
    # what a SIGKILL during a save leaves: its staging folder and segments no published manifest names
    (run / ".checkpoint-000001-x7k2").mkdir(parents=True)
    (run / ".checkpoint-000001-x7k2" / "trainer.json").write_text("{")
    for agent in ("protagonist", "adversary"):
        (run / SEGMENTS / agent).mkdir(parents=True)
        (run / SEGMENTS / agent / "checkpoint-000001-x7k2-0-40.npz").write_bytes(b"torn")
    single = AdversarialTrainer(
        _model(UACERSAC, ProtagonistView, 3, 1000), None, method="sac", n_iterations=1, episodes_per_agent=1
    )
    single.learn()
    final = single.save(run)
    assert sorted(path.name for path in run.iterdir()) == ["LATEST", final.name, SEGMENTS]
    assert [path.name for path in (run / SEGMENTS).iterdir()] == ["protagonist"]  # no adversary: removed
    manifest = json.loads((final / manifest_name("protagonist")).read_text())
    assert {file.name for file in (run / SEGMENTS / "protagonist").iterdir()} == {
        segment["file"] for segment in manifest["segments"]
    }
    resumed = AdversarialTrainer.load(run, env=_pendulum)
    assert_same_buffer(resumed.protagonist.replay_buffer, single.protagonist.replay_buffer)


def test_previous_format_checkpoints_still_load(tmp_path: Path) -> None:
    run = _trainer("uacer-tqc", 1000)
    run.n_iterations = 2
    run.learn()
    folder = run.save(tmp_path)
    # rewrite it as format 1 wrote it: pickled buffers, no format number, no segments
    for agent, model in run.models.items():
        model.save_replay_buffer(folder / f"{agent}_replay_buffer.pkl")
        (folder / manifest_name(agent)).unlink()
    shutil.rmtree(tmp_path / SEGMENTS)
    state = json.loads((folder / "trainer.json").read_text())
    del state["checkpoint_format"]
    (folder / "trainer.json").write_text(json.dumps(state))
    loaded = AdversarialTrainer.load(tmp_path, env=_pendulum)
    for agent, model in run.models.items():
        assert_same_buffer(model.replay_buffer, loaded.models[agent].replay_buffer)
    again = loaded.save(tmp_path)  # the first save after it writes the filled part as segments
    assert sorted(p.name for p in (tmp_path / SEGMENTS / "adversary").iterdir()) == [f"{again.name}-0-80.npz"]
    state["checkpoint_format"] = 9
    (again / "trainer.json").write_text(json.dumps(state))
    with pytest.raises(ValueError, match="is a checkpoint of format 9; this sb3_uacer reads formats 1 and 2"):
        AdversarialTrainer.load(tmp_path, env=_pendulum)

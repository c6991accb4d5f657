"""Replay buffers in checkpoints, stored as append-only ``.npz`` segments instead of one pickle.

SB3's ``save_replay_buffer`` pickles the whole preallocated arrays: with ``buffer_size`` 1e6 that is
228-236 MB per agent (WalkerRun, ``benchmarks/checkpoint_cost.md``) at every checkpoint, however few transitions are stored. Here a
checkpoint writes only the rows added since the previous checkpoint, as one ``.npz`` segment (two
where the ring wraps around) under ``<root>/replay/<name>/``, and a small JSON manifest in the
checkpoint's folder lists, in write order, the segments that rebuild the buffer: rows
``start..stop`` of every per-row array, plus ``pos``, ``full`` and the buffer's layout. Segments
are never modified; one whose rows were all overwritten by newer ones (after a wrap-around) leaves
the manifest, and ``published`` deletes the files the newest manifest no longer names.

Which rows are new is known from ``num_timesteps`` (``n_envs`` per added transition) and checked
against ``pos`` and ``full``; when they disagree (transitions added or skipped outside the
training loop, more than a whole buffer added, another folder), the filled part is written whole.
Nothing is unpickled: segments load with ``allow_pickle=False`` and the zip's CRC-32 checks them.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_uacer.common.files import sync
from sb3_uacer.common.registry import class_path

FORMAT = "sb3_uacer.replay_buffer"
VERSION = 1
"""Version of the manifest layout; ``restore`` refuses any other."""

SEGMENTS = "replay"
"""Folder of the checkpoint root that holds the segments, one subfolder per buffer name."""

_METADATA = frozenset(
    {
        "buffer_size",
        "observation_space",
        "action_space",
        "obs_shape",
        "action_dim",
        "pos",
        "full",
        "device",
        "n_envs",
        "optimize_memory_usage",
        "handle_timeout_termination",
    }
)
"""Attributes of SB3's ``ReplayBuffer`` / ``DictReplayBuffer`` that the model rebuilds, or the manifest holds."""


def manifest_name(name: str) -> str:
    """File name, in a checkpoint's folder, of the manifest of buffer ``name``."""
    return f"{name}_replay_buffer.json"


def _fields(buffer: ReplayBuffer | None) -> dict[str, np.ndarray]:
    """The per-row arrays of ``buffer`` by name (``observations.<key>`` for dict observations)."""
    if isinstance(buffer, HerReplayBuffer):
        raise ValueError(
            "HerReplayBuffer is not supported by the incremental replay-buffer checkpoint (it rewrites "
            "past rows' episode lengths and keeps info dicts): save with save_replay_buffers=False, "
            "or use SB3's model.save_replay_buffer()"
        )
    if not isinstance(buffer, ReplayBuffer):
        raise TypeError(f"expected an SB3 ReplayBuffer, got {type(buffer).__name__}")
    fields: dict[str, np.ndarray] = {}
    unknown = []
    for attr, value in vars(buffer).items():
        if attr in _METADATA:
            continue
        arrays = value if isinstance(value, dict) else {None: value}
        for key, array in arrays.items():
            if (
                not isinstance(array, np.ndarray)
                or array.dtype.hasobject
                or array.ndim < 2
                or array.shape[:2] != (buffer.buffer_size, buffer.n_envs)
            ):
                unknown.append(attr)
                break
            fields[attr if key is None else f"{attr}.{key}"] = array
    if unknown:
        raise ValueError(
            f"{type(buffer).__name__} holds state the incremental replay-buffer checkpoint does not store: "
            f"{', '.join(unknown)}; it stores SB3's ReplayBuffer and DictReplayBuffer (per-row arrays of "
            "shape (buffer_size, n_envs, ...)); save with save_replay_buffers=False for other buffers"
        )
    return fields


def check_supported(buffer: ReplayBuffer | None) -> None:
    """Raise a ``ValueError`` now, before training, for a buffer ``write`` could not store (a
    ``TypeError`` for no buffer at all)."""
    _fields(buffer)


def _layout(buffer: ReplayBuffer) -> dict[str, Any]:
    return {
        "buffer_class": class_path(buffer),
        "buffer_size": buffer.buffer_size,
        "n_envs": buffer.n_envs,
        "optimize_memory_usage": buffer.optimize_memory_usage,
        "handle_timeout_termination": buffer.handle_timeout_termination,
        "fields": {
            name: {"dtype": array.dtype.str, "shape": list(array.shape[1:])}
            for name, array in _fields(buffer).items()
        },
    }


def _filled_stop(buffer: ReplayBuffer) -> int:
    """End of the rows that hold data; with ``optimize_memory_usage`` row ``pos`` holds the last next-obs."""
    if buffer.full:
        return buffer.buffer_size
    return buffer.pos + int(buffer.optimize_memory_usage) if buffer.pos else 0


def _ring_ranges(start: int, count: int, size: int) -> list[tuple[int, int]]:
    """``count`` rows of a ring of ``size`` rows from row ``start``, as one or two ``(start, stop)``."""
    stop = start + count
    if stop <= size:
        return [(start, stop)]
    return [(start, size), (0, stop - size)]


def _live(segments: list[dict[str, Any]], size: int) -> list[dict[str, Any]]:
    """``segments`` (in write order) less those whose rows newer segments all overwrite."""
    covered = np.zeros(size, dtype=bool)
    live = []
    for segment in reversed(segments):
        rows = covered[segment["start"] : segment["stop"]]
        if not rows.all():
            live.append(segment)
            rows[:] = True
    return live[::-1]


def _latest(root: Path, pointer: str) -> str | None:
    try:
        return (root / pointer).read_text().strip()
    except FileNotFoundError:
        return None


@dataclass
class _Published:
    root: Path
    checkpoint: str
    manifest: dict[str, Any]


class ReplayCheckpointer:
    """Writes and restores replay buffers of the checkpoints in one or more checkpoint roots.

    Remembers, per buffer name, the manifest of the newest checkpoint it published or restored,
    so that the next checkpoint in the same root writes only the rows added since then.

    :param pointer: the file of a checkpoint root that names its newest published checkpoint
    """

    def __init__(self, pointer: str) -> None:
        self.pointer = pointer
        self._published: dict[str, _Published] = {}

    def _previous(self, name: str, root: Path, layout: dict[str, Any]) -> dict[str, Any] | None:
        """The manifest that the new one may extend: the published one in ``root``, same layout."""
        previous = self._published.get(name)
        if previous is None or previous.root != root or _latest(root, self.pointer) != previous.checkpoint:
            return None
        manifest = previous.manifest
        return manifest if all(manifest[key] == value for key, value in layout.items()) else None

    def _new_ranges(
        self, buffer: ReplayBuffer, num_timesteps: int, previous: dict[str, Any] | None
    ) -> list[tuple[int, int]] | None:
        """Row ranges added since ``previous``; ``None``: write the filled part whole."""
        if previous is None:
            return None
        size, extra = buffer.buffer_size, int(buffer.optimize_memory_usage)
        added, rest = divmod(num_timesteps - previous["num_timesteps"], buffer.n_envs)
        position = previous["pos"] + added
        expected = (position % size, previous["full"] or position >= size)
        if added < 0 or rest or added + extra > size or (buffer.pos, buffer.full) != expected:
            return None
        if added == 0:
            return []
        # with optimize_memory_usage row pos of the previous checkpoint (its last next-obs) changes too
        return _ring_ranges(previous["pos"], added + extra, size)

    def write(self, name: str, buffer: ReplayBuffer, num_timesteps: int, folder: Path) -> dict[str, Any]:
        """Write the new rows of ``buffer`` as segments and its manifest into the checkpoint ``folder``.

        ``folder`` is the (unpublished) checkpoint folder inside the checkpoint root; the segments go to
        ``<root>/replay/<name>/``, named after ``folder``. ``num_timesteps`` is the model's: it grows by
        ``n_envs`` with every transition added.
        """
        root = folder.parent
        layout = _layout(buffer)
        previous = self._previous(name, root, layout)
        ranges = self._new_ranges(buffer, num_timesteps, previous)
        segments = [] if previous is None or ranges is None else list(previous["segments"])
        if ranges is None:
            stop = _filled_stop(buffer)
            ranges = [(0, stop)] if stop else []
        directory = root / SEGMENTS / name
        directory.mkdir(parents=True, exist_ok=True)
        fields = _fields(buffer)
        for start, stop in ranges:
            file = f"{folder.name.lstrip('.')}-{start}-{stop}.npz"
            with open(directory / file, "xb") as stream:
                # typed Any: mypy would otherwise match a field to savez's allow_pickle (numpy >= 2.1)
                segment: dict[str, Any] = {field: array[start:stop] for field, array in fields.items()}
                np.savez(stream, **segment)
                stream.flush()
                os.fsync(stream.fileno())  # on disk before a checkpoint that names it is published
            segments.append({"file": file, "start": start, "stop": stop})
        sync(directory)
        manifest = {
            "format": FORMAT,
            "version": VERSION,
            **layout,
            "pos": buffer.pos,
            "full": buffer.full,
            "num_timesteps": num_timesteps,
            "segments": _live(segments, buffer.buffer_size),
        }
        (folder / manifest_name(name)).write_text(json.dumps(manifest, indent=1))
        return manifest

    def published(self, folder: Path) -> None:
        """The checkpoint ``folder`` is now the root's newest: remember its manifests, delete other segments.

        Call it once the root's pointer names ``folder``; segments that a killed save left are deleted too.
        """
        root = folder.parent
        directories = (root / SEGMENTS).glob("*") if (root / SEGMENTS).is_dir() else []
        for directory in directories:
            path = folder / manifest_name(directory.name)
            manifest = json.loads(path.read_text()) if path.is_file() else None
            if manifest is None:
                self._published.pop(directory.name, None)
            else:
                self._published[directory.name] = _Published(root, folder.name, manifest)
            keep = set() if manifest is None else {segment["file"] for segment in manifest["segments"]}
            for file in directory.glob("*.npz"):
                if file.name not in keep:
                    file.unlink(missing_ok=True)
            if manifest is None and not any(directory.iterdir()):
                directory.rmdir()

    def restore(self, name: str, buffer: ReplayBuffer, folder: Path) -> dict[str, Any]:
        """Fill the empty ``buffer`` (of the original capacity) from the checkpoint ``folder``; returns its manifest."""
        path = folder / manifest_name(name)
        manifest = json.loads(path.read_text())
        if manifest.get("format") != FORMAT or manifest.get("version") != VERSION:
            raise ValueError(
                f"{path} is a replay-buffer manifest of format {manifest.get('format')!r} version "
                f"{manifest.get('version')!r}; this sb3_uacer reads {FORMAT!r} version {VERSION}"
            )
        layout = _layout(buffer)
        differences = [
            f"{key}: checkpoint {manifest[key]!r}, model {value!r}"
            for key, value in layout.items()
            if manifest[key] != value
        ]
        if differences:
            raise ValueError(f"the {name}'s replay buffer does not match {path}: " + "; ".join(differences))
        if buffer.pos or buffer.full:
            raise ValueError(f"restore the {name}'s replay buffer into an empty buffer, got pos {buffer.pos}")
        fields = _fields(buffer)
        directory = folder.parent / SEGMENTS / name
        for segment in manifest["segments"]:
            start, stop = segment["start"], segment["stop"]
            with np.load(directory / segment["file"], allow_pickle=False) as stored:
                if sorted(stored.files) != sorted(fields):
                    raise ValueError(
                        f"{directory / segment['file']} holds {stored.files}, expected {list(fields)}"
                    )
                for field, array in fields.items():
                    rows = stored[field]
                    if rows.shape != (stop - start, *array.shape[1:]) or rows.dtype != array.dtype:
                        raise ValueError(
                            f"{directory / segment['file']}: {field} has shape {rows.shape} and dtype "
                            f"{rows.dtype}, expected {(stop - start, *array.shape[1:])} and {array.dtype}"
                        )
                    array[start:stop] = rows
        buffer.pos, buffer.full = manifest["pos"], manifest["full"]
        self._published[name] = _Published(folder.parent, folder.name, manifest)
        return manifest

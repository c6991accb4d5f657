"""Suite-wide settings: one torch thread (small networks on 2 cores are fastest so) and no GPU.

CUDA is hidden from this process (``CUDA_VISIBLE_DEVICES=""``) unless the caller chose the visible
devices; ``SB3_UACER_TESTS_HID_CUDA=1`` then records that, so the GPU tests can show the devices to
their own subprocesses (this process's CUDA state is fixed at its first query, which SB3 makes in
most tests).
"""

import os

os.environ.setdefault("SB3_UACER_TESTS_HID_CUDA", "0" if "CUDA_VISIBLE_DEVICES" in os.environ else "1")
os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")

import torch

import sb3_uacer.envs  # noqa: F401  (picks MUJOCO_GL before a test module or conftest imports mujoco)

torch.set_num_threads(1)

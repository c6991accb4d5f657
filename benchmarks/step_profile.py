"""Where a gradient step's time goes: torch's profiler over UACERSAC (or SB3 SAC) train() steps, per op.

Builds the model of ``throughput.py`` (Pendulum-v1, 3 x 256, batch 256), fills the buffer, then
profiles ``--steps`` gradient steps and prints each op's self time per step, grouped into matmuls,
casts and copies, activations, the optimiser and the rest.

    python benchmarks/step_profile.py --threads 2 --k 5 --precision fp32
    python benchmarks/step_profile.py --threads 1 --k 5 --precision bf16 --top 30
    python benchmarks/step_profile.py --threads 2 --k 5 --sb3
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import torch as th
from stable_baselines3 import SAC
from torch.profiler import ProfilerActivity, profile

from sb3_uacer import UACERSAC

GROUPS = {
    "matmul": ("bmm", "baddbmm", "mm", "addmm", "linear"),
    "cast / copy": ("copy_", "_to_copy", "to", "clone", "cat", "contiguous"),
    "activation": ("relu", "elu", "leaky_relu", "threshold", "clamp", "exp", "MemberActivations"),
    "optimizer": ("adam", "Adam", "lerp", "zero_grad"),
}


def group_of(name: str) -> str:
    op = name.removeprefix("aten::")
    for group, keys in GROUPS.items():
        if any(op == key or op.startswith(key + "_") or key in op for key in keys):
            return group
    return "other"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--k", type=int, default=5)
    parser.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    parser.add_argument("--diversity", default="on", choices=["on", "off"])
    parser.add_argument("--sb3", action="store_true", help="profile SB3's SAC with n_critics=K instead")
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--top", type=int, default=20)
    args = parser.parse_args(argv)

    th.set_num_threads(args.threads)
    policy_kwargs = dict(net_arch=[256, 256, 256], n_critics=args.k)
    common = dict(batch_size=256, learning_starts=256, seed=0, device="cpu")
    if args.sb3:
        model = SAC("MlpPolicy", "Pendulum-v1", policy_kwargs=policy_kwargs, **common)
    else:
        policy_kwargs["diversity"] = args.diversity == "on"
        model = UACERSAC(
            "MlpPolicy", "Pendulum-v1", policy_kwargs=policy_kwargs, precision=args.precision, **common
        )
    model.learn(300)
    model.train(20, 256)  # warm up the kernels
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        model.train(args.steps, 256)
    events = [e for e in prof.key_averages() if not e.key.startswith(("Optimizer.", "autograd::"))]
    per_step = {e.key: (e.self_cpu_time_total / args.steps / 1000, e.count / args.steps) for e in events}
    total = sum(ms for ms, _ in per_step.values())
    groups: dict[str, float] = defaultdict(float)
    for name, (ms, _) in per_step.items():
        groups[group_of(name)] += ms
    name = f"SB3 SAC n_critics={args.k}" if args.sb3 else f"UACERSAC K={args.k} {args.precision}"
    print(f"{name}, {args.threads} thread(s): {total:.2f} ms per gradient step (profiled, self time)\n")
    print("| group | ms per step | share |\n|---|---|---|")
    for group, ms in sorted(groups.items(), key=lambda item: -item[1]):
        print(f"| {group} | {ms:.2f} | {ms / total:.0%} |")
    print("\n| op | calls per step | ms per step |\n|---|---|---|")
    for op, (ms, calls) in sorted(per_step.items(), key=lambda item: -item[1][0])[: args.top]:
        print(f"| {op} | {calls:.0f} | {ms:.3f} |")


if __name__ == "__main__":
    main()

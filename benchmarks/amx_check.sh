#!/usr/bin/env bash
# The CPU measurements of the mixed-precision issue in one unattended run (~40 minutes on 2 cores),
# for a session whose CPU has AMX (lscpu flag amx_bf16): throughput against SB3's SAC, fp32 and bf16
# in one process, on 1 and 2 threads, with glibc's malloc and with keep_freed_memory(); the gradient
# step alone; and the per-op profiles. Results go to the folder given as the first argument.
#
#   bash benchmarks/amx_check.sh /tmp/amx > /tmp/amx.log 2>&1 &
#
# Nothing else should run meanwhile (this VM's timings move 10-20% under load). A CPU without
# native bf16 refuses precision="bf16": PRECISIONS=fp32 ROUNDS=1 STEPS=3 PROFILE_STEPS=2 runs the
# same steps there as a dry run.
set -euo pipefail
out=${1:?usage: bash benchmarks/amx_check.sh OUT_FOLDER}
precisions=${PRECISIONS:-fp32 bf16}
rounds=${ROUNDS:-5}
steps=${STEPS:-100}
profile_steps=${PROFILE_STEPS:-20}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
{
    date -u
    lscpu | grep -E "^(Model name|CPU\(s\)|Thread|Core)"
    echo "flags: $(grep -o -w -E 'amx_bf16|amx_tile|avx512_bf16|avx512f' /proc/cpuinfo | sort -u | tr '\n' ' ')"
    python -c "import torch; print('torch', torch.__version__, torch.backends.cpu.get_cpu_capability())"
    git log -1 --format="commit %h %s"
} 2>&1 | tee "$out/machine.txt"

throughput() {  # name, then throughput.py's arguments
    local name=$1
    shift
    python benchmarks/throughput.py --precision $precisions --rounds "$rounds" --steps "$steps" "$@" \
        --write "$out/$name.md" 2>&1 | tee "$out/$name.log"
}
# the targets: K = 5 with diversity on 1 and 2 threads, K = 2 with diversity on 1 thread
throughput env_1thread --threads 1 --ks 2 5 10
throughput env_2threads --threads 2 --ks 2 5
turn=0
for malloc in glibc keep glibc keep; do  # in turn, each in a process of its own
    throughput "train_1thread_${malloc}_$((++turn))" --threads 1 --ks 2 5 --train-only --malloc "$malloc"
done
throughput train_2threads --threads 2 --ks 5 --train-only --malloc keep

profile() {  # name, then step_profile.py's arguments
    local name=$1
    shift
    python benchmarks/step_profile.py --k 5 --steps "$profile_steps" "$@" 2>&1 | tee "$out/profile_$name.txt"
}
for precision in $precisions; do
    profile "${precision}_on_1thread" --threads 1 --precision "$precision" --diversity on
    profile "${precision}_off_1thread" --threads 1 --precision "$precision" --diversity off
    profile "${precision}_on_2threads" --threads 2 --precision "$precision" --diversity on
done
profile sb3_2threads --threads 2 --sb3
echo "done: $(date -u)" | tee -a "$out/machine.txt"

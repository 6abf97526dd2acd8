#!/bin/bash
# First GPU call of a session: MJX's JAX backend bench (then the step-time ablation if
# PROFILE=1). LIMIT (s, default 290), BATCHES (default 4000,16000,400) and BUDGET (s after which
# no new batch size starts, default 150) size it to the device time left. Expects PYTHONPATH
# with mujoco/mujoco-mjx; results to $OUT.
start=$(date +%s)
left() { echo $(( $1 - ($(date +%s) - start) )); }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee $OUT/gpu.txt
timeout $(left ${LIMIT:-290}) python3 -m mjx_gripper bench --object capsule --size large \
    --batches ${BATCHES:-4000,16000,400} --steps 600 --peer 400 --budget ${BUDGET:-150} \
    --out $OUT 2>&1 | tee $OUT/bench.log
[ "$PROFILE" = 1 ] && timeout $(left 540) python3 benchmarks/gpu_profile.py $OUT 4000 2>&1 \
    | grep -v "^Warp\|^   \|Module" | tee $OUT/profile.log
echo "call A done after $(( $(date +%s) - start )) s"

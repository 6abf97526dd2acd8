#!/bin/bash
# Second GPU call (machine still warm from call A): assemble and install warp-lang from the two
# carried parts, then the MuJoCo Warp step profile (benchmarks/warp_profile.py at WORLDS, if
# PROFILE=1), the Warp bench with run.warp_fused=true (batch sizes BATCHES, no new one after
# BUDGET s) and the reference-hand check on the GPU (if CHECK is not 0). With PERSTEP=1 the bench runs again at
# PERSTEP_BATCHES (default 400,16000) with run.warp_fused=false (one custom call per physics
# step) into $OUT/per-step. LIMIT (s, default 300) bounds the call;
# the bench gets at most 2/3 of what is left after the profile, and the check runs only if over
# 60 s are left. Results to $OUT.
start=$(date +%s)
left() { echo $(( $1 - ($(date +%s) - start) )); }
test -d /tmp/site/mujoco -a -f /tmp/wp/part1 || { echo "COLD: machine was not kept warm"; exit 3; }
cat /tmp/wp/part1 .wp2/part2 | xz -dc | tar x -C /tmp/site || exit 4
python3 -c "import warp; warp.init(); print('warp', warp.__version__)" 2>&1 | tail -3
[ "$PROFILE" = 1 ] && timeout $(left $(( ${LIMIT:-300} / 2 ))) \
    python3 benchmarks/warp_profile.py $OUT ${WORLDS:-400,4000,16000} 2>&1 \
    | grep -v "^Warp\|^   [A-Z\"]\|Module\|^     /\|^     \"c" | tee $OUT/warp-profile.log
timeout $(( $(left ${LIMIT:-300}) * 2 / 3 )) python3 -m mjx_gripper bench --backend warp \
    --object capsule --size large --batches ${BATCHES:-400,4000,16000,64000} --steps 600 \
    --peer 400 --budget ${BUDGET:-120} --set run.warp_fused=true --out $OUT 2>&1 \
    | grep -v "^Warp\|^   \|Module" | tee $OUT/bench-warp.log
[ "$PERSTEP" = 1 ] && timeout $(( $(left ${LIMIT:-300}) - 10 )) python3 -m mjx_gripper bench \
    --backend warp --object capsule --size large --batches ${PERSTEP_BATCHES:-400,16000} \
    --steps 600 --budget 60 --set run.warp_fused=false --out $OUT/per-step 2>&1 \
    | grep -v "^Warp\|^   \|Module" | tee $OUT/bench-warp-per-step.log
[ "$CHECK" != 0 ] && [ $(left ${LIMIT:-300}) -gt 60 ] && timeout $(left ${LIMIT:-300}) \
    python3 benchmarks/backend_check.py $OUT warp 60 2>&1 \
    | grep -v "^Warp\|^   \|Module" | tee $OUT/check.log
echo "call B done after $(( $(date +%s) - start )) s"

#!/bin/bash
# Second GPU call (machine still warm from call A): assemble and install warp-lang from the two
# carried parts, then, most decisive first:
#   1. the Warp bench with run.warp_fused=true (one custom call per control period) at BATCHES
#      (default 400,16000,4000,64000; no new batch size after BUDGET s), with the peer (PEER
#      worlds, default 400; 0 skips it), into $OUT;
#   2. if PERSTEP=1, the same bench with run.warp_fused=false (one call per physics step) at
#      PERSTEP_BATCHES (default 400,16000), into $OUT/per-step: the baseline on the same card;
#   3. for each RUNSxGENERATIONS in EVOLVE (e.g. "1x6 30x3"), benchmarks/gpu_evolve.py on the
#      large capsule with Warp (run.warp_fused=EVOLVE_FUSED, default true): seconds a generation;
#   4. if PROFILE=1, the MuJoCo Warp step profile (benchmarks/warp_profile.py at WORLDS);
#   5. if CHECK is not 0 and over 60 s are left, the reference-hand check on the GPU.
# LIMIT (s, default 300) bounds the call. Results to $OUT.
start=$(date +%s)
left() { echo $(( $1 - ($(date +%s) - start) )); }
filter() { grep -v "^Warp\|^   [A-Z\"]\|Module\|^     /\|^     \"c\|iterations limit\|warn_overflow"; }
test -d /tmp/site/mujoco -a -f /tmp/wp/part1 || { echo "COLD: machine was not kept warm"; exit 3; }
cat /tmp/wp/part1 .wp2/part2 | xz -dc | tar x -C /tmp/site || exit 4
python3 -c "import warp; warp.init(); print('warp', warp.__version__)" 2>&1 | tail -3
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee $OUT/gpu.txt
timeout $(( $(left ${LIMIT:-300}) * 1 / 2 )) python3 -m mjx_gripper bench --backend warp \
    --object capsule --size large --batches ${BATCHES:-400,16000,4000,64000} --steps 600 \
    --peer ${PEER:-400} --budget ${BUDGET:-120} --set run.warp_fused=true --out $OUT 2>&1 \
    | filter | tee $OUT/bench-warp.log
[ "$PERSTEP" = 1 ] && timeout $(( $(left ${LIMIT:-300}) * 1 / 2 )) python3 -m mjx_gripper bench \
    --backend warp --object capsule --size large --batches ${PERSTEP_BATCHES:-400,16000} \
    --steps 600 --peer 0 --budget 60 --set run.warp_fused=false --out $OUT/per-step 2>&1 \
    | filter | tee $OUT/bench-warp-per-step.log
[ -n "$EVOLVE" ] && for spec in $EVOLVE; do  # e.g. "1x6 30x3": runs x generations
    timeout $(( $(left ${LIMIT:-300}) - 20 )) python3 benchmarks/gpu_evolve.py $OUT capsule \
        ${spec%x*} ${spec#*x} 4000 run.backend=warp run.warp_fused=${EVOLVE_FUSED:-true} 2>&1 \
        | filter | tee -a $OUT/evolve.log
done
[ "$PROFILE" = 1 ] && timeout $(( $(left ${LIMIT:-300}) - 15 )) \
    python3 benchmarks/warp_profile.py $OUT ${WORLDS:-400,16000} 2>&1 \
    | filter | tee $OUT/warp-profile.log
[ "$CHECK" != 0 ] && [ $(left ${LIMIT:-300}) -gt 60 ] && timeout $(left ${LIMIT:-300}) \
    python3 benchmarks/backend_check.py $OUT warp 60 2>&1 | filter | tee $OUT/check.log
echo "call B done after $(( $(date +%s) - start )) s"

#!/bin/bash
# Second GPU call (machine still warm from call A): assemble and install warp-lang from the two
# carried parts, then the Warp bench and the reference-hand check on the GPU. LIMIT (s, default
# 300) bounds the call; the check runs only if over 60 s of it are left. Results to $OUT.
start=$(date +%s)
left() { echo $(( $1 - ($(date +%s) - start) )); }
test -d /tmp/site/mujoco -a -f /tmp/wp/part1 || { echo "COLD: machine was not kept warm"; exit 3; }
cat /tmp/wp/part1 .wp2/part2 | xz -dc | tar x -C /tmp/site || exit 4
python3 -c "import warp; warp.init(); print('warp', warp.__version__)" 2>&1 | tail -3
timeout $(left $(( ${LIMIT:-300} * 2 / 3 ))) python3 -m mjx_gripper bench --backend warp --object capsule --size large \
    --batches 400,4000,16000,64000 --steps 600 --peer 400 --budget 120 --out $OUT 2>&1 \
    | grep -v "^Warp\|^   \|Module" | tee $OUT/bench-warp.log
[ $(left ${LIMIT:-300}) -gt 60 ] && timeout $(left ${LIMIT:-300}) python3 benchmarks/backend_check.py $OUT warp 60 2>&1 \
    | grep -v "^Warp\|^   \|Module" | tee $OUT/check.log
echo "call B done after $(( $(date +%s) - start )) s"

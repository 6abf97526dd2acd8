#!/bin/bash
# The last GPU call of a lease: installs the payload, then traces the Warp rollout
# (benchmarks/rollout_trace.py) at WORLDS (default 400,16000) for STEPS (default 1000) physics
# steps, in one process per variant.
# Payload: site_payload.sh's four parts (calls 1-3 each carry .spN and copy .spN/pN to /tmp/wp;
# this call carries .sp4), unpacked into /tmp/site; or, after gpu_call_a.sh has installed the
# wheels, warp-lang from warp_payload.sh's two parts (.wp2/part2 carried now or copied to /tmp/wp
# by the call before).
# Variants (VARIANTS picks and orders them; default "base unroll10 nocb fused"; empty: none):
#   base      the rollout as it is, plus (BASE_MODES, default rollout,bare) the bare mjx.step
#             scan; its HLO and 400-world raw trace kept unless KEEP_BASE=0
#   unroll10  the inner loop over a control period's 10 steps unrolled (UNROLL=10)
#   nocb      XLA's command buffers (CUDA graphs of XLA's own kernels) off
#   fused     run.warp_fused=true (one custom call a control period)
#   tol6      physics.tolerance=1e-6 (mujoco_warp's own float32 floor; MJX passes MuJoCo's 1e-8)
#   sync      the host waits for each Warp graph to finish before launching what follows (SYNC=1)
#   gmin1     XLA puts even single kernels into command buffers (xla_gpu_graph_min_graph_size=1)
#   syncg     sync and gmin1 together
#   itN       physics.iterations=N (the Newton cap, default 50; NOTES section 18)
# Then for each RUNSxGENERATIONS:TOLERANCE in EVOLVE (e.g. "1x6:1e-6 1x6:1e-8"),
# benchmarks/gpu_evolve.py on the large capsule with Warp at that tolerance.
# Then for each W in SWEEP (e.g. "1 3"; "1-off" with run.reuse_fitness=false), `mjx-gripper
# sweep` of the capsule's grid share
# (3 sizes x SWEEP_SEEDS=10 seeds, 100 x 4 x 4000 steps, SWEEP_GENS=5 generations) with W
# workers on this one GPU, timed, its lines stamped and summarised (sweep_timing.py: per-worker
# generation times, steady env-steps/s; NOTES section 14's prediction: up to ~2x with 2-3).
# SWEEP_SET (space-separated KEY=VALUE) adds --set overrides to every sweep.
# LIMIT (s, default 540) bounds the call; a step starts only with over 60 s left. Results to $OUT.
start=$(date +%s)
left() { echo $(( ${LIMIT:-540} - ($(date +%s) - start) )); }
filter() { grep --line-buffered -v "^Warp\|Module\|^     /\|iterations limit"; }  # Warp's load messages
if [ -f /tmp/wp/p1 ]; then  # site_payload.sh's parts
    cp .sp4/p4 /tmp/wp/ 2>/dev/null; mkdir -p /tmp/site
    ls /tmp/wp/p2 /tmp/wp/p3 /tmp/wp/p4 > /dev/null || { echo "COLD: a part is missing"; exit 3; }
    cat /tmp/wp/p1 /tmp/wp/p2 /tmp/wp/p3 /tmp/wp/p4 | xz -dc | tar x -C /tmp/site || exit 4
else  # warp_payload.sh's parts
    part2=.wp2/part2; [ -f $part2 ] || part2=/tmp/wp/part2
    test -d /tmp/site/mujoco -a -f /tmp/wp/part1 -a -f $part2 \
        || { echo "COLD: machine was not kept warm"; exit 3; }
    cat /tmp/wp/part1 $part2 | xz -dc | tar x -C /tmp/site || exit 4
fi
export PYTHONPATH=/tmp/site:$PWD:$PWD/benchmarks PYTHONUNBUFFERED=1
python3 -c "import warp; warp.init(); print('warp', warp.__version__)" 2>&1 | tail -1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee $OUT/gpu.txt
for v in ${VARIANTS-base unroll10 nocb fused}; do
    [ $(left) -gt 60 ] || { echo "skipped $v: $(left) s left"; continue; }
    modes=rollout; [ $v = base ] && modes=${BASE_MODES:-rollout,bare}
    case $v in
        base) export KEEP=${KEEP_BASE:-1} ;; unroll10) export UNROLL=10 ;;
        nocb) export XLA_FLAGS=--xla_gpu_enable_command_buffer= ;; fused) export SET=run.warp_fused=true ;;
        tol6) export SET=physics.tolerance=1e-6 ;; sync) export SYNC=1 ;;
        gmin1) export XLA_FLAGS=--xla_gpu_graph_min_graph_size=1 ;;
        syncg) export SYNC=1 XLA_FLAGS=--xla_gpu_graph_min_graph_size=1 ;;
        it[0-9]*) export SET=physics.iterations=${v#it} ;;
    esac
    timeout $(( $(left) - 10 )) python3 benchmarks/rollout_trace.py $OUT $v ${WORLDS:-400,16000} \
        ${STEPS:-1000} $modes 2>&1 | filter | tee -a $OUT/call.log
    unset KEEP UNROLL XLA_FLAGS SET SYNC
done
for spec in $EVOLVE; do  # RUNSxGENERATIONS:TOLERANCE, e.g. "1x5:1e-6 1x5:1e-8"
    [ $(left) -gt 60 ] || { echo "skipped evolve $spec: $(left) s left"; continue; }
    rg=${spec%:*}
    timeout $(( $(left) - 10 )) python3 benchmarks/gpu_evolve.py $OUT capsule ${rg%x*} ${rg#*x} \
        4000 run.backend=warp physics.tolerance=${spec#*:} 2>&1 | filter | grep -v warn_overflow \
        | tee -a $OUT/call.log
done
for spec in $SWEEP; do  # W or W-off: W workers on this one GPU; -off: run.reuse_fitness=false
    w=${spec%-off}; sets=; [ $w != $spec ] && sets="--set run.reuse_fitness=false"
    for kv in $SWEEP_SET; do sets="$sets --set $kv"; done  # e.g. physics.iterations=8
    [ $(left) -gt 90 ] || { echo "skipped sweep $spec: $(left) s left"; continue; }
    t0=$(date +%s); rm -rf /tmp/sweep-$spec
    timeout $(( $(left) - 10 )) python3 -m mjx_gripper sweep --objects capsule \
        --sizes large medium small --seeds ${SWEEP_SEEDS:-10} --population 100 \
        --generations ${SWEEP_GENS:-5} --steps 4000 --backend warp --workers $w $sets \
        --no-report --out /tmp/sweep-$spec 2>&1 | filter | grep --line-buffered -v warn_overflow \
        | python3 benchmarks/sweep_timing.py stamp | tee $OUT/sweep-$spec.log | cut -d" " -f2- \
        | tee -a $OUT/call.log
    echo "sweep $spec ($w worker(s) on one GPU): $(( $(date +%s) - t0 )) s" | tee -a $OUT/call.log
    python3 benchmarks/sweep_timing.py summarise $OUT/sweep-$spec.log /tmp/sweep-$spec $w \
        $OUT/sweep-$spec.json 2>&1 | tee -a $OUT/call.log
done
echo "trace call done after $(( $(date +%s) - start )) s"

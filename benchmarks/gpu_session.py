"""One device call's worth of benchmarks (run on the GPU machine; results to $OUT).

Usage: python benchmarks/gpu_session.py OUTDIR STEPS W1,W2,... [key=value config overrides]
"""
import json
import sys
import time
from pathlib import Path

from mjx_gripper.bench import run_bench
from mjx_gripper.config import load_config

out = Path(sys.argv[1])
steps = int(sys.argv[2])
sizes = tuple(int(x) for x in sys.argv[3].split(","))
overrides = dict(a.split("=", 1) for a in sys.argv[4:] if not a.startswith("peer="))
peer = int(dict(a.split("=", 1) for a in sys.argv[4:]).get("peer", 400))
cfg = load_config(overrides=overrides)
t = time.time()
r = run_bench(cfg, batch_sizes=sizes, num_steps=steps, peer_worlds=peer, out_dir=out)
r["overrides"] = overrides
(out / f"bench-{int(t)}.json").write_text(json.dumps(r, indent=2))

"""A `python -c` program shared by the CLI tests: runs `mjx_gripper.cli.main` with its
arguments and reports whether jax was imported by the time it returned or exited."""

PROBE = """
import sys
from mjx_gripper.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as e:
    code = e.code
print("jax imported:", "jax" in sys.modules)
sys.exit(code)
"""

"""`python -m mjx_gripper <command>`: the same command line as `mjx-gripper` (cli.py)."""

from mjx_gripper.cli import main

raise SystemExit(main())

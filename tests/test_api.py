"""The package's public names resolve, and importing the package loads neither jax nor mujoco."""

import subprocess
import sys


def test_import_is_light_and_every_public_name_resolves():
    code = ("import sys, mjx_gripper; light = 'jax' not in sys.modules and "
            "'mujoco' not in sys.modules; "
            "missing = [n for n in mjx_gripper.__all__ if getattr(mjx_gripper, n, None) is None];"
            " print(light, missing)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip().splitlines()[-1]
    assert out == "True []"

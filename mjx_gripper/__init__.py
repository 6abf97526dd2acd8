"""mjx_gripper: evolve gripper morphologies with a genetic algorithm on MuJoCo MJX."""

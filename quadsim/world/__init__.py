"""The simulated world around the vehicle. :mod:`quadsim.world.aero`: how the wind pushes it (drag), the gusts'
world-frame wind velocity and the per-physics-step hook that applies the drag in MuJoCo."""

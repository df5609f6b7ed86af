"""Physics substeps under the wind's drag in one compiled loop: ``mj_step`` called from numba.

Between two sensor samples a control step is a run of physics steps, each the drag of the air-relative
velocity written into ``xfrc_applied`` and one ``mj_step``; written in Python, the hook and the call are a large
share of the physics step's own cost. ``fly_drag_span`` runs the same steps compiled: the drag with the operations of
``quadsim.world.aero.WindForce`` in their order (the same numbers), MuJoCo's own ``mj_step`` from the library the
bindings load, on the bindings' ``mjModel`` and ``mjData`` (their ``_address``), and the averaging IMU's sum of
``sensordata`` after each step, as ``TruthWorld`` keeps it. The flight is the Python loop's bit for bit (tested).

``AVAILABLE`` is False without numba (``QUADSIM_NO_NUMBA=1``), or when MuJoCo's shared library cannot be found
beside the bindings; the Python loop then runs, the reference.
"""

from __future__ import annotations

import abc
import glob
import os

import mujoco

from estimators.kernels.compiler import AVAILABLE as _NUMBA
from estimators.kernels.compiler import numba


def _load_mujoco() -> bool:
    """Make MuJoCo's shared library beside the bindings (the one they loaded) visible to compiled code by its
    symbols; False when there is none or it cannot be loaded."""
    found = sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))
    if not found:
        return False
    try:
        import llvmlite.binding

        llvmlite.binding.load_library_permanently(found[0])
    except (OSError, RuntimeError, ImportError):
        return False
    return True


AVAILABLE = _NUMBA and _load_mujoco()

#: physics steps (summed over a population's vehicles) a flight must plan for the compiled loop to pay its one-off
#: cost: the first compiled call in a process starts numba's machinery, which a short single run would not recover
#: (benchmarks/bench_population.py and bench_run.py measure both sides)
WORTH_COMPILING_STEPS = 200_000


def worth_compiling(physics_steps: int) -> bool:
    """Whether a flight of ``physics_steps`` physics steps (all its vehicles') flies its substeps compiled: a long
    one, or any once numba runs in this process (a campaign worker's later trials, a run's filters)."""
    return AVAILABLE and (physics_steps >= WORTH_COMPILING_STEPS or loaded())


def loaded() -> bool:
    """Whether numba's machinery already runs in this process, so that the loop costs little more to load: it, or
    one of the filters' kernels (``estimators.kernels``), has run."""
    if not AVAILABLE:
        return False
    from estimators import kernels

    return any(k.signatures for k in (fly_drag_span, kernels.fill_normals, kernels.quadrotor_step,
                                      kernels.quadrotor_step_each, kernels.weighted_moments))


class FliesSpans(abc.ABC):
    """A physics hook that can fly a run of physics steps itself, faster than being called before each
    (``quadsim.world.truth.TruthWorld.step`` asks it first)."""

    @abc.abstractmethod
    def fly_span(self, world, start: int, stop: int) -> int:
        """Fly ``world``'s physics steps ``start`` to ``stop - 1`` as calling the hook before each ``mj_step``
        would, as far as it can; the step reached (``start`` when it cannot fly them)."""

if AVAILABLE:
    import math

    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def pointer(typingctx, address):
        """The memory at ``address`` (an integer: an array's ``ctypes.data``) as a pointer, for ``numba.carray``:
        how a compiled loop over several vehicles reaches each one's MuJoCo buffers."""

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)

        return numba.types.voidptr(numba.types.intp), codegen

    # mj_step(const mjModel*, mjData*), resolved by name when the kernel is linked (so the kernel can be cached)
    _mj_step_c = numba.types.ExternalFunction("mj_step", numba.types.void(numba.types.intp, numba.types.intp))

    @numba.njit(cache=True)
    def fly_drag_span(model_address, data_address, qvel, qpos, wrench, wind_x, wind_z, force, first, count, kx, kz,
                      cop, ivx, ivz, ipitch, sensordata, accel, gyro, imu_sum):
        """``count`` physics steps from index ``first`` of the wind (and of ``force``, which gets each step's drag
        ``(fx, fz)``): drag ``-k |v_air| v_air`` per axis into ``wrench`` (the body's row of ``xfrc_applied``),
        its moment about the centre of mass when ``cop`` is not 0, then ``mj_step``; with ``accel`` >= 0 the
        accelerometer's x and z and the gyro's pitch rate are added to ``imu_sum`` after each step."""
        for j in range(count):
            i = first + j
            fx = -kx * abs(qvel[ivx] - wind_x[i]) * (qvel[ivx] - wind_x[i])
            fz = -kz * abs(qvel[ivz] - wind_z[i]) * (qvel[ivz] - wind_z[i])
            wrench[0] = fx
            wrench[2] = fz
            if cop != 0.0:
                theta = qpos[ipitch]
                wrench[4] = cop * (math.cos(theta) * fx + math.sin(theta) * fz)
            force[i, 0] = fx
            force[i, 1] = fz
            _mj_step_c(model_address, data_address)
            if accel >= 0:
                imu_sum[0] += sensordata[accel]
                imu_sum[1] += sensordata[accel + 2]
                imu_sum[2] += sensordata[gyro + 1]
else:
    fly_drag_span = None

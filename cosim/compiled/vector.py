"""N copies of one diagram stepped in one compiled call, each its own FMU instance.

:class:`VectorKernel` writes and compiles (numba, cached on disk as the
engine's loop: ``cosim.compiled.codegen.load_loop``) the step of an
environment over ``N`` instances of a diagram that share its structure:
for each active instance ``i``, ``period`` communication steps from its own
step ``k[i]``, each the blocks after the set points (``back``), the plant's
three FMI calls through instance ``i``'s C function pointers, then the
sources of the next step (``front``) and the divergence criterion of
``cosim.metrics`` on the plant's states. No Python runs per instance or
per step.

Then, where the step ran through or diverged, the instance's observation
and reward (``cosim.gym.env.TrackEnv``'s, by the same operations:
:class:`Observe` names the slots).

The generated ``loop(lo, hi, period, t0, h, max_err, arrays, active, status,
blocks)`` steps the instances ``lo`` to ``hi - 1`` (it releases the GIL:
threads may step disjoint ranges at once) and takes in ``arrays``
``(values, k, info, fvals, calls, vr_in, u, vr_out, y, step_out, obs,
reward, taus, weights)``: ``values`` (N x slots, the master's slots), ``k`` (N,
each instance's step), ``calls`` (N x 4: set, doStep, get, the instance, as
addresses), the value references, the FMU buffers ``u``, ``y``,
``step_out`` (N rows each), ``obs`` (N x observation) and ``reward`` (N)
written, ``taus`` the lookahead times (s), ``weights`` ``(hover thrust (N),
effort weight)``; in ``blocks``, ``(c0, s0, c1,
s1, ...)``, per block its constants (one tuple, or a typed list with one
tuple per instance: the seeded sources) and its states (N x state). It writes ``status[i]``: 0 ran
through, 1 diverged (``info[i, 0]`` the signal: 0 phi, 1 theta, 2 x, 3 y,
4 z; ``fvals[i]`` its value), 2 an FMI call failed (``info[i, 0]`` 1 set, 2
doStep, 3 get; ``info[i, 1]`` its status), 3 a law raised (a non-finite
input).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..metrics import TILT_LIMIT
from .codegen import load_loop

__all__ = ["VectorKernel", "Observe", "DIVERGENCE_SIGNALS"]

#: the arrays of the loop's ``arrays`` argument, in this order
_ARRAYS = ("values", "k", "info", "fvals", "calls", "vr_in", "u", "vr_out", "y", "step_out",
           "obs", "reward", "taus", "weights")

#: the signals of ``info[i, 0]`` when ``status[i]`` is 1
DIVERGENCE_SIGNALS = ("phi", "theta", "x", "y", "z")


@dataclass(frozen=True)
class Observe:
    """The slots of the observation and the reward: the references' position,
    velocity and acceleration (x y z each), the sensed position and the
    other nine sensed states of the observation, the plant's position, and
    the block (an index of :attr:`VectorKernel.blocks`) whose state holds
    the action."""

    ref: tuple[int, ...]
    vel: tuple[int, ...]
    acc: tuple[int, ...]
    sensed_xyz: tuple[int, ...]
    sensed_rest: tuple[int, ...]
    true_xyz: tuple[int, ...]
    action_block: str


class VectorKernel:
    """The compiled step of N instances (module docstring).

    Parameters
    ----------
    schedule : cosim.master.Schedule
        Of one instance's diagram (the same for all).
    front, back : list of str
        The blocks before and after the set points, in execution order.
    per_instance : set of str
        The blocks whose constants differ between instances.
    divergence : tuple of int
        The slots of the plant's ``phi theta x y z`` and the trajectory's
        ``x_ref y_ref z_ref``.
    fmi_version : int
        The plant's FMI version (2 or 3).
    observe : Observe
        The slots of the observation and the reward.
    """

    def __init__(self, schedule, front: list[str], back: list[str], per_instance: set[str],
                 divergence: tuple[int, ...], fmi_version: int, observe: Observe):
        self.schedule = schedule
        self.blocks = list(back) + list(front)  # the law arguments c<j>, s<j>, in this order
        self.front, self.back = front, back
        self.per_instance = per_instance
        self.divergence = divergence
        self.fmi_version = fmi_version
        self.observe = observe
        self.lines: list[str] = []
        d = schedule.diagram
        self.source = self._source()
        self.loop = load_loop(self.source, [(n, d.blocks[n].law) for n in self.blocks])

    def emit(self, depth: int, line: str) -> None:
        self.lines.append("    " * depth + line)

    def _source(self) -> str:
        # few arguments: CPython passes more than about 30 through a list numba refuses
        self.emit(0, "def loop(lo, hi, period, t0, h, max_err, arrays, active, status, blocks):")
        # one's arrays borrowed (cosim.compiled.fmi.borrowed): no reference counts per instance
        self.emit(1, f"({', '.join(_ARRAYS)}) = arrays")
        self.emit(1, f"shared = ({', '.join(f'borrowed({a})' for a in _ARRAYS)})")
        pairs = "".join(f"(blocks[{2 * j}], borrowed(blocks[{2 * j + 1}])), "
                        for j in range(len(self.blocks)))
        self.emit(1, f"own = ({pairs})")
        self.emit(1, "for i in range(lo, hi):")
        self.emit(2, "if active[i]:")
        self.emit(3, "try:")
        self.emit(4, "status[i] = one(i, period, t0, h, max_err, shared, own)")
        self.emit(3, "except Exception:  # a law's NonFiniteInput")
        self.emit(4, "status[i] = 3")
        self.emit(1, "return 0")
        self.emit(0, "")
        self.emit(0, "")
        self.emit(0, "@njit(cache=True, nogil=True)")
        self.emit(0, "def one(i, period, t0, h, max_err, arrays, blocks):")
        self.emit(1, f"({', '.join(_ARRAYS)}) = arrays")
        self._begin()
        self.emit(1, "kk = k[i]")
        self.emit(1, "end = kk + period")
        self.emit(1, "code = 0")
        self.emit(1, "while kk < end:")
        self.emit(2, "t = t0 + kk * h")
        self._blocks(2, self.back)
        self._plant(2)
        self.emit(2, "kk += 1")
        self.emit(2, "t = t0 + kk * h")
        self._blocks(2, self.front)
        self._diverged(2)
        self._end()
        return "\n".join(self.lines) + "\n"

    def _begin(self) -> None:
        for name, code in (("set_real", 0), ("do_step", 1), ("get_real", 2), ("comp", 3)):
            self.emit(1, f"{name} = calls[i, {code}]")
        for name in ("vr_in", "vr_out"):
            self.emit(1, f"{name}_p = {name}.ctypes.data")
        for name in ("u", "y", "step_out"):
            self.emit(1, f"{name}_i = {name}[i]")
            self.emit(1, f"{name}_p = {name}_i.ctypes.data")
        for j, name in enumerate(self.blocks):
            c = f"blocks[{j}][0]"
            self.emit(1, f"cc{j} = {c}[i]" if name in self.per_instance else f"cc{j} = {c}")
            self.emit(1, f"ss{j} = blocks[{j}][1][i]")
        for j in range(1, self.schedule.n_values):
            self.emit(1, f"v{j} = values[i, {j}]")

    def _blocks(self, depth: int, names: list[str]) -> None:
        rates = self.schedule.diagram.rates
        for name in names:
            j = self.blocks.index(name)
            a, z = self.schedule.slices[name]
            outs = ", ".join(f"v{m}" for m in range(a, z))
            outs = f"({outs},)" if z - a == 1 else (outs or "_")
            ins = "".join(f", v{m}" for m in self.schedule.input_slots[name])
            line = f"{outs} = law{j}(cc{j}, ss{j}, t{ins})"
            rate = rates.get(name, 1)
            if rate == 1:
                self.emit(depth, line)
            else:
                self.emit(depth, f"if kk % {rate} == 0:")
                self.emit(depth + 1, line)

    def _plant(self, depth: int) -> None:
        plant = self.schedule.diagram.plant
        ins = self.schedule.input_slots[plant]
        a, z = self.schedule.slices[plant]
        for m, j in enumerate(ins):
            self.emit(depth, f"u_i[{m}] = v{j}")
        v = f"fmi{self.fmi_version}"
        step = ("fmi2_do_step(do_step, comp, t, h)" if self.fmi_version == 2 else
                "fmi3_do_step(do_step, comp, t, h, step_out_p)")
        for code, call in ((1, f"{v}_array_call(set_real, comp, vr_in_p, {len(ins)}, u_p)"),
                           (2, step),
                           (3, f"{v}_array_call(get_real, comp, vr_out_p, {z - a}, y_p)")):
            self.emit(depth, f"st = {call}")
            self.emit(depth, "if st > 1:")
            self.emit(depth + 1, f"info[i, 0] = {code}")
            self.emit(depth + 1, "info[i, 1] = st")
            self.emit(depth + 1, "code = 2")
            self.emit(depth + 1, "break")
        for m, j in enumerate(range(a, z)):
            self.emit(depth, f"v{j} = y_i[{m}]")

    def _diverged(self, depth: int) -> None:
        phi, theta, x, y, z, x_ref, y_ref, z_ref = self.divergence
        for signal, test in ((0, f"abs(v{phi})"), (1, f"abs(v{theta})")):
            self.emit(depth, f"e = {test}")
            self.emit(depth, f"if e >= {TILT_LIMIT!r}:")
            self._stop(depth + 1, signal)
        for signal, (pos, ref) in enumerate(((x, x_ref), (y, y_ref), (z, z_ref)), start=2):
            self.emit(depth, f"e = abs(v{ref} - v{pos})")
            self.emit(depth, "if e > max_err:")
            self._stop(depth + 1, signal)

    def _stop(self, depth: int, signal: int) -> None:
        self.emit(depth, f"info[i, 0] = {signal}")
        self.emit(depth, "fvals[i] = e")
        self.emit(depth, "code = 1")
        self.emit(depth, "break")

    def _end(self) -> None:
        self.emit(1, "k[i] = kk")
        for j in range(1, self.schedule.n_values):
            self.emit(1, f"values[i, {j}] = v{j}")
        self._observation()
        self.emit(1, "return code")

    def _observation(self) -> None:
        """TrackEnv's observation and reward, operation by operation."""
        ob = self.observe
        self.emit(1, "o = obs[i]")
        for m in range(3):
            self.emit(1, f"o[{m}] = v{ob.ref[m]} - v{ob.sensed_xyz[m]}")
        for m, j in enumerate(ob.sensed_rest):
            self.emit(1, f"o[{3 + m}] = v{j}")
        self.emit(1, "for p in range(taus.shape[0]):")
        self.emit(2, "tau = taus[p]")
        self.emit(2, "half = 0.5 * tau * tau")
        for m in range(3):
            self.emit(2, f"o[12 + 3 * p + {m}] = (v{ob.ref[m]} + tau * v{ob.vel[m]} + half * "
                         f"v{ob.acc[m]} - v{ob.sensed_xyz[m]})")
        for m in range(3):
            self.emit(1, f"e{m} = v{ob.ref[m]} - v{ob.true_xyz[m]}")
        a = f"ss{self.blocks.index(ob.action_block)}"
        self.emit(1, f"thrust = ({a}[2] - weights[0]) / weights[0]")
        self.emit(1, f"effort = {a}[0] * {a}[0] + {a}[1] * {a}[1] + thrust * thrust")
        self.emit(1, "reward[i] = -(e0 * e0 + e1 * e1 + e2 * e2) - weights[1] * effort")

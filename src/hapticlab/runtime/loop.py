"""The haptic loop: its own process, its own core, a fixed-rate tick.

Why a process (docs/runtime.md has the measurements): a thread of the main
process shares its global interpreter lock and its garbage collector, so a
consumer that draws a plot or parses a file stalls the loop for
milliseconds. A separate process has its own interpreter: nothing the
consumers do can hold it. It is pinned to one core, its garbage collector
is frozen and disabled after start-up, and the tick allocates no Python
containers (only floats, which the collector never tracks), reading and
writing preallocated arrays in shared memory (:mod:`.shared`).

Each tick ``k`` (period ``T``, absolute deadlines ``t_0 + k T``, so timing
errors do not accumulate):

1. wait for the deadline (spinning by default, :mod:`.clock`); note the
   deviation of this tick's start from the
   previous one's plus ``T``, and an overrun if it exceeds ``T / 2`` (more
   than 1.5 periods); a tick later than a whole period re-bases the schedule
   rather than bursting to catch up;
2. take a pending scene change (:class:`.shared.Mailbox`) and advance any ramp
   (every table entry moves linearly; :meth:`.live.LiveRun.set_scene` refuses
   to ramp a row that is not linear in its fields, a virtual mass's);
3. ``fresh = driver.read(raw)`` and the reading's plausibility (in Python);
4. one compiled call (:func:`.live_tick.live_step`): when fresh, the offline
   engine's compiled pieces (:mod:`hapticlab.engine.tick`: the sensors'
   conditioning, the environment's force at the measured position and
   velocity with its dynamic objects as they stand at ``t_k``, logged as
   ``measured_environment_force_N`` before the law advances them, for an
   impedance law exactly the force it renders, an admittance law evaluating its
   environment at its virtual model's position; then the control law,
   ``Controller.kernel``), and always the safety stage
   (:func:`.safety.safety_step`), which gives the duty; ``driver.write(duty)``;
5. the tick's row is published (:class:`.shared.RowRing`).

On the way out (the run's end, a stop request, SIGTERM, the main process
dying, or an error) the device is zeroed first.
"""

from __future__ import annotations

import ctypes
import dataclasses
import gc
import os
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..controllers.base import Controller, kernel_address
from ..device.sensors import (
    CURRENT,
    FORCE,
    MEASUREMENT_SIZE,
    POSITION,
    SENSOR_STATE_SIZE,
    VELOCITY,
)
from ..device.sensors import SENSOR_STATE_PREVIOUS_POSITION as S_PREVIOUS
from ..device.sensors import SENSOR_STATE_STARTED as S_STARTED
from ..engine.setup import environment_state_start, sensor_parameters
from ..environment import ENV_STATE_PER_ROW
from ..errors import HapticlabError
from .clock import wait_until
from .driver import RAW_POSITION, RAW_SIZE
from .drivers import DeviceURL, make_driver
from .layout import TickLayout
from .live_tick import LIVE_FORCES_SIZE, RENDERED_FORCE, TRUE_FORCE, live_step
from .safety import (
    FAULT_DEVICE,
    FAULT_DRIVER,
    FAULT_ESTOP,
    FAULT_IMPLAUSIBLE,
    FAULT_NONE,
    S_CLAMPED,
    S_FAULT,
    S_MISSED,
    S_SCALE,
    SafetyLimits,
    clear_fault,
    initial_safety_state,
)
from .shared import HISTOGRAM_BINS, LOOP_ENDED, LOOP_RUNNING, C, I, SharedBlock

PR_SET_TIMERSLACK = 29
#: the loop process's switch interval (s): how soon the guard thread gets the lock
SWITCH_INTERVAL_S = 0.0002


class _ParentGone(Exception):
    """The main process was gone when the loop had something to tell it."""
MCL_CURRENT, MCL_FUTURE = 1, 2


@dataclass(frozen=True)
class LoopConfig:
    """Everything the loop's process needs, pickled to it at its start."""

    controller: Controller
    scenario: object
    device_url: DeviceURL
    period: float
    n_ticks: int            # 0: until stopped
    safety: SafetyLimits
    wait_mode: str
    cpu: int | None
    realtime: bool
    shared: SharedBlock
    layout: TickLayout
    spin_ns: int = 200_000  # hybrid wait: spin for this long before each deadline
    #: extra keyword arguments of :func:`.drivers.make_driver` (an orphan guard's, C2)
    driver_kwargs: dict = dataclasses.field(default_factory=dict)


class _Guard:
    """The loop's last line: a thread that ends the process when the loop cannot.

    It sleeps in ``select`` (holding no lock the loop needs, and never waking on a
    timer, so that it never takes the interpreter's lock from the loop) until one
    of three things happens: SIGTERM arrives (the interpreter's C-level handler
    writes it to a wakeup pipe even while the main thread is stuck in a driver's
    call, where no Python handler can run); the main process dies, even by
    ``kill -9`` (its end of the socket pair reads as closed); or the loop is done.
    In the first two cases it asks the loop to stop; if the loop has not finished
    ``GRACE_S`` later (a driver hung in a read, say), it zeroes the device itself
    and ends the process. (The kernel's parent-death signal is not used: it fires
    when the *thread* that started the process exits.)
    """

    GRACE_S = 1.0

    def __init__(self, stop_signal: list, conn) -> None:
        self.stop_signal = stop_signal
        self.driver = None
        self.finished = threading.Event()
        self.wakeup, write_end = os.pipe()
        os.set_blocking(write_end, False)
        signal.set_wakeup_fd(write_end)
        self._done_r, self._done_w = os.pipe()
        self._parent = socket.socket(fileno=os.dup(conn.fileno()))
        threading.Thread(target=self._watch, name="hapticlab-loop-guard", daemon=True).start()

    def done(self) -> None:
        self.finished.set()
        os.write(self._done_w, b"x")

    def _parent_gone(self) -> bool:
        try:
            return self._parent.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT) == b""
        except BlockingIOError:
            return False
        except OSError:
            return True

    def _watch(self) -> None:
        import select

        while True:
            ready, _, _ = select.select([self.wakeup, self._parent, self._done_r], [], [])
            if self._done_r in ready or self.finished.is_set():
                return
            if self.wakeup in ready:
                os.read(self.wakeup, 64)  # SIGTERM, the only signal with a handler
            elif not self._parent_gone():
                continue
            self.stop_signal[0] = True
            if self.finished.wait(self.GRACE_S):
                return
            if self.driver is not None:
                self.driver.zero()
            os._exit(3)


#: PF_EXITING in /proc/PID/stat's flags: the kernel sets it first thing in do_exit, before
#: it tears down the process's memory (tens of ms for a large Python process, over
#: 100 ms for the loop's mlocked one) and only then closes its files and signals its
#: parent: the socket's EOF and the pidfd come that much later
PF_EXITING = 0x4


def stat_says_exiting(data: bytes) -> bool:
    """Whether a ``/proc/PID/stat`` line says the process is exiting: its state is Z or X,
    or its flags (field 9) hold PF_EXITING; an empty read (gone) says so too."""
    if not data:
        return True
    # "pid (comm) state ppid pgrp session tty_nr tpgid flags ...": comm may hold spaces
    # and parentheses, so the fields start after the last ")"
    fields = data[data.rfind(b")") + 2:].split(b" ", 7)
    return fields[0] in (b"Z", b"X", b"x") or bool(int(fields[6]) & PF_EXITING)


class ProcessWatch:
    """Whether a process has begun to exit, read from ``/proc/PID/stat`` (open once; a
    ``pread`` of a few microseconds). True once it is exiting, a zombie or gone."""

    def __init__(self, pid: int) -> None:
        try:
            self._fd: int | None = os.open(f"/proc/{pid}/stat", os.O_RDONLY)
        except OSError:  # no procfs: the socket's EOF and the pidfd remain
            self._fd = None

    def exiting(self) -> bool:
        if self._fd is None:
            return False
        try:
            data = os.pread(self._fd, 1024, 0)
        except OSError:  # ESRCH: reaped
            return True
        return stat_says_exiting(data)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _rt_runtime_us() -> int | None:
    try:
        with open("/proc/sys/kernel/sched_rt_runtime_us") as f:
            return int(f.read())
    except (OSError, ValueError):
        return None


def _isolate(cpu: int | None, realtime: bool, spinning: bool = False) -> dict:
    """Pin to ``cpu``, lock memory (no page faults mid-run) and, with ``realtime``, ask
    for the real-time FIFO scheduler; say what was granted."""
    info = {"cpu": None, "scheduler": "SCHED_OTHER", "memory_locked": False}
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {cpu})
            info["cpu"] = cpu
        except OSError:
            pass
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        info["memory_locked"] = libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0
        libc.prctl(PR_SET_TIMERSLACK, 1)  # wake from sleep within 1 ns of asked, not 50 us
    except (OSError, AttributeError):
        pass
    throttle = _rt_runtime_us()
    if realtime and spinning and throttle not in (None, -1):
        # a FIFO task that never sleeps uses up the kernel's real-time share
        # (sched_rt_runtime_us of each second) and is then stopped for the rest:
        # a 50 ms stall every second (bench/bench_rt.py measured it)
        info["note"] = (f"the FIFO scheduler was not taken: a spinning loop would be "
                        f"throttled by the kernel every second (sched_rt_runtime_us = "
                        f"{throttle}); --wait hybrid takes it")
    elif realtime and hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            info["scheduler"] = "SCHED_FIFO"
        except (OSError, PermissionError):
            pass
    return info


def _send(conn, message) -> bool:
    """Send to the main process; False (and nothing raised) when it is gone: a main
    process killed during the start leaves no traceback here, only the zeroed device."""
    try:
        conn.send(message)
        return True
    except (OSError, EOFError):  # BrokenPipeError, ConnectionResetError among them
        return False


def loop_main(config: LoopConfig, conn) -> None:
    """The loop process's entry point; reports on ``conn``: ready/error, then done."""
    stop_signal = [False]
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process handles Ctrl-C

    def on_term(signum, frame):
        stop_signal[0] = True

    signal.signal(signal.SIGTERM, on_term)
    # the guard thread must get the interpreter's lock within a fraction of a period
    # when the main process dies, not after the default 5 ms switch interval: it asks
    # for the lock only then, so the loop pays nothing for it otherwise
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    guard = _Guard(stop_signal, conn)
    try:
        views = config.shared.views()
    except (OSError, ValueError) as err:  # not the layout this process expects
        _send(conn, ("error", f"the haptic loop could not map its shared memory: {err}"))
        return
    driver = None
    report: dict = {}
    try:
        driver = make_driver(config.device_url, config.scenario, config.period,
                             **config.driver_kwargs)
        guard.driver = driver
        driver.open()
        ctrl = config.controller
        if ctrl.needs_force_sensor and not driver.has_force_sensor:
            raise HapticlabError(
                f"controller.architecture = {ctrl.name!r} needs a force sensor, and the "
                f"device {config.device_url.text} has none")
        report = _isolate(config.cpu, config.realtime, config.wait_mode == "spin")
        report.update(_run(config, driver, views, stop_signal, conn, report))
    except _ParentGone:
        pass  # the main process died while the loop started: zero below, say nothing
    except HapticlabError as err:
        _send(conn, ("error", str(err)))
    except Exception as err:  # a defect: still zero the device, then report it
        _send(conn, ("error", f"the haptic loop failed: {type(err).__name__}: {err}"))
    finally:
        if driver is not None:
            driver.zero()
            try:
                driver.close()
            except Exception:
                pass
            report["counters"] = dict(driver.counters)
        views.control[C["state"]] = LOOP_ENDED
        guard.done()
        _send(conn, ("done", report))


class LoopCore:
    """The tick's logic, apart from the waiting: the real loop and the lock-step tests
    run this same code (tests/loop_harness.py steps it with a clock given by hand).

    ``__init__`` allocates and checks everything once; :meth:`begin` starts the
    schedule at ``t0`` (ns); each :meth:`tick` takes the time its tick really started
    (ns, after the wait) and does steps 1 to 5 of the module docstring; the next
    deadline is then :attr:`deadline`. ``clock`` (ns) stamps the end of each tick's
    work; the harness gives one that does not move.
    """

    def __init__(self, config: LoopConfig, driver, views, clock=time.perf_counter_ns) -> None:
        ctrl = config.controller
        self.config = config
        self.driver = driver
        self.views = views
        self.clock = clock
        period = self.period = config.period
        # its address, looked up once: the law passed as its dispatcher is converted
        # again every tick (hapticlab.compiled.CompiledFunction)
        self.kernel = kernel_address(ctrl.kernel)
        device = ctrl.device
        # the sensors' parameters as every run packs them (engine/setup.py)
        self.sens_p = sensor_parameters(device, period)
        self.sens_s = np.zeros(SENSOR_STATE_SIZE)
        self.cstate = ctrl.initial_state()
        self.cstate0 = self.cstate.copy()
        # the environment's state: the tail of the controller's (a view, made once)
        self.env_start = environment_state_start(ctrl)
        self.env_state = self.cstate[self.env_start:]
        # the environment's force at the measured and (simulated device) the true state
        self.forces = np.zeros(LIVE_FORCES_SIZE)
        self.out = np.zeros(ctrl.output_size)
        self.raw = np.zeros(RAW_SIZE)
        self.meas = np.zeros(MEASUREMENT_SIZE)
        self.meas[FORCE] = np.nan
        self.table = ctrl.environment_table.copy()
        self.packed_live = ctrl.packed.copy()
        self.packed = self.packed_live.view()
        self.packed.setflags(write=False)  # the law's signature takes read-only parameters
        self.limits = config.safety.pack(device, driver.has_force_sensor,
                                         driver.has_current_sensor, period)
        self.safety = initial_safety_state()
        # scene ramps: from, delta and the target, preallocated
        t = self.table
        self.table_from, self.table_to, self.table_delta = t.copy(), t.copy(), np.zeros_like(t)
        pl = self.packed_live
        self.packed_from, self.packed_to, self.packed_delta = (pl.copy(), pl.copy(),
                                                               np.zeros_like(pl))
        self.ramp_ticks = 0
        self.ramp_done = 0
        # implausible readings: the farthest a reading may move per second of time that
        # passed is the velocity limit, plus one encoder count (the quantization)
        self.v_limit = config.safety.velocity_limit
        n_counts = device.encoder.counts_per_rev
        self.count_m = device.ratio * 2.0 * np.pi / n_counts if n_counts > 0 else 0.0
        # a simulated device advances exactly one period per tick, whatever the wall clock
        # did; a real one by the time that passed (its own clock's, where it tells)
        self.stepped = bool(getattr(driver, "steps_with_loop", False))

        layout = config.layout
        self.row = row = np.zeros(layout.size)
        col = {name: n for n, name in enumerate(layout.columns)}
        self.col = col
        self.i_true = [col[n] for n in ("position_m", "velocity_m_per_s", "current_A",
                                        "hand_force_N", "hand_position_m",
                                        "environment_force_N")]
        for n in self.i_true:
            row[n] = np.nan
        row[col["duty_applied_before"]] = np.nan
        self.internal = [col[f"controller.{n}"] for n in ctrl.internal_signals]
        self.env_cols = [(n, c, col[name]) for name, where, n, c
                         in ctrl.environment.recorded_columns() if where == "table"]
        self.env_state_cols = [(ENV_STATE_PER_ROW * n + j, col[name]) for name, where, n, j
                               in ctrl.environment.recorded_columns() if where == "state"]
        self.sim = getattr(driver, "sim", None)
        # the true state a simulated device gives live_step (a dummy without one)
        self.truth = self.sim.z if self.sim is not None else np.zeros(3)
        self.has_truth = 1 if self.sim is not None else 0
        self.period_ns = int(round(period * 1e9))
        # an overrun: a tick starting more than 1.5 periods after the previous one
        self.late_ns = self.period_ns + self.period_ns // 2

    def warm(self) -> None:
        """Run every compiled function once on copies, before the clock starts."""
        live_step(self.kernel, self.packed, self.cstate.copy(), self.table.copy(),
                  self.env_start, self.sens_p, self.sens_s.copy(), 0.0, 0.0,
                  np.zeros(RAW_SIZE), self.meas.copy(), self.out.copy(), self.limits,
                  initial_safety_state(), 1, 0, 0, self.truth.copy(), self.has_truth,
                  self.forces.copy())
        clear_fault(initial_safety_state(), 0.0)
        self.driver.warm()

    def begin(self, t0: int) -> None:
        """Start the schedule: the first tick is due at ``t0`` (ns)."""
        self.t0 = t0
        self.deadline = t0
        self.previous = t0  # the previous tick's start (ns)
        self.clears_seen = int(self.views.control[C["clear"]])
        self.n_faults = 0
        self.overruns = 0
        self.stale = 0
        self.busy = 0
        self.max_dev = 0
        self.missed_run_max = 0
        self.mismatch = 0
        self.after_ramp = 0
        self.scaled_down = 0
        self.saturated = 0
        self.ramped = False  # the start ramp has reached 1
        self.last_duty = 0.0  # the duty written the tick before
        self.last_fresh_k = -1
        self.last_fresh_ns = t0
        self.last_reading_time = float("nan")
        self.k = 0
        self.end = t0

    # -- one tick ---------------------------------------------------------------------
    def tick(self, start: int) -> None:
        """Tick ``k``, started at ``start`` (ns): steps 1-5 of the module docstring."""
        missed = self._timing(start)
        k = self.k
        t_nom = k * self.period
        t_wall = (start - self.t0) * 1e-9
        self._scene()
        fresh = self._sense(k, t_nom, start)
        duty = self._command(k, t_nom, t_wall, fresh, missed)
        self._publish(k, t_nom, t_wall, start, fresh, duty)
        self.k = k + 1

    def _timing(self, start: int) -> int:
        """Step 1: the period's deviation, overruns, the periods missed; the next deadline
        (a tick later than a whole period re-bases the schedule, never bursts)."""
        control = self.views.control
        gap = start - self.previous
        period_ns = self.period_ns
        missed = 0
        if self.k > 0:
            dev = abs(gap - period_ns)
            b = dev // 1000
            self.views.histogram[b if b < HISTOGRAM_BINS else HISTOGRAM_BINS - 1] += 1
            if dev > self.max_dev:
                self.max_dev = dev
                control[C["max_deviation_ns"]] = dev
            if gap > self.late_ns:
                # the periods that passed without a tick: round(gap / T) - 1, 1 from 1.5 T
                missed = (gap + period_ns // 2) // period_ns - 1
                self.overruns += 1
                control[C["overruns"]] = self.overruns
        self.previous = start
        self.deadline += period_ns
        if start - self.deadline > period_ns:
            self.deadline = start + period_ns  # hopelessly late: re-base, do not burst
        return missed

    def _scene(self) -> None:
        """Step 2: a pending scene change, applied atomically, and the ramp to it."""
        mailbox = self.views.mailbox
        if mailbox.pending():
            self.table_from[:] = self.table
            self.packed_from[:] = self.packed_live
            ramp_s = mailbox.take(self.table_to, self.packed_to)
            np.subtract(self.table_to, self.table_from, out=self.table_delta)
            np.subtract(self.packed_to, self.packed_from, out=self.packed_delta)
            self.ramp_ticks = max(1, int(round(ramp_s / self.period)))
            self.ramp_done = 0
        if self.ramp_done < self.ramp_ticks:
            self.ramp_done += 1
            if self.ramp_done == self.ramp_ticks:
                self.table[:] = self.table_to
                self.packed_live[:] = self.packed_to
            else:
                a = self.ramp_done / self.ramp_ticks
                np.multiply(self.table_delta, a, out=self.table)
                np.add(self.table, self.table_from, out=self.table)
                np.multiply(self.packed_delta, a, out=self.packed_live)
                np.add(self.packed_live, self.packed_from, out=self.packed_live)

    def _latch(self, code: float, k: int, t_wall: float, text: str = "") -> None:
        """Latch a fault the loop found (not the safety stage), zero the device first."""
        if self.safety[S_FAULT] == 0.0:
            self.safety[S_FAULT] = code
            self.driver.zero()
            if text and self.n_faults < self.views.faults.shape[0]:
                self.views.set_fault_text(self.n_faults, text)
            self.n_faults = _log_fault(self.views.faults, self.views.control, self.n_faults,
                                       t_wall, k, code)

    def _sense(self, k: int, t_nom: float, start: int) -> bool:
        """Step 3: read, check the reading is plausible, condition, step the law."""
        control = self.views.control
        inputs = self.views.inputs
        sim = self.sim
        row = self.row
        safety = self.safety
        if sim is not None:
            # the hand's target where a view dragged it (NaN: the scenario's motion)
            sim.hand_request = (inputs[I["hand_target_m"]] if inputs[I["hand_active"]]
                                else float("nan"))
            z = sim.z
            row[self.i_true[0]] = z[0]
            row[self.i_true[1]] = z[1]
            row[self.i_true[2]] = z[2]
        # a request to clear a latched fault, taken before this tick's readings
        if control[C["clear"]] != self.clears_seen:
            self.clears_seen = int(control[C["clear"]])
            if safety[S_FAULT] != 0.0 and not control[C["estop"]]:
                clear_fault(safety, t_nom)
                self.cstate[:] = self.cstate0  # a law's integrators restart with the force
                self.sens_s[:] = 0.0  # and the filters, which may hold the NaN that faulted
                self.last_fresh_k = -1  # no previous reading to difference against
                self.last_reading_time = float("nan")
        driver = self.driver
        raw = self.raw
        t_wall = (start - self.t0) * 1e-9
        try:
            fresh = driver.read(raw)
        except Exception:
            fresh = False
            self._latch(FAULT_DRIVER, k, t_wall)
        if not fresh:
            self.stale += 1  # the command is held, and so is the logged environment force
            return False
        # what the device says it did over the period that just ended (contract C1)
        applied = driver.duty_applied
        row[self.col["duty_applied_before"]] = applied
        expected = driver.duty_commanded_for_applied
        if expected != expected:
            expected = self.last_duty
        mismatch = applied == applied and abs(applied - expected) > DUTY_TOLERANCE
        row[self.col["duty_mismatch"]] = 1.0 if mismatch else 0.0
        if mismatch:
            self.mismatch += 1
            control[C["duty_mismatch"]] = self.mismatch
        if driver.device_fault:
            self._latch(FAULT_DEVICE, k, t_wall, driver.device_fault)
        # the time that really passed since the previous fresh reading, in periods: by
        # the device's clock where it tells, by ticks for a simulated device stepped with
        # the loop, else by the wall clock
        when = driver.reading_time_s
        if when == when:
            spans = (when - self.last_reading_time) / self.period
        elif self.stepped:
            spans = float(k - self.last_fresh_k)
        else:
            spans = (start - self.last_fresh_ns) / self.period_ns
        sens_s = self.sens_s
        if sens_s[S_STARTED] > 0.0 and self.last_fresh_k >= 0:
            prior_x = sens_s[S_PREVIOUS]
            step_m = abs(raw[RAW_POSITION] - prior_x)
            # an implausible reading (a spoofed or corrupt STATE): farther than the velocity
            # limit allows over the time that passed, plus one encoder count
            passed = spans if spans >= 1.0 else 1.0  # (NaN: the device's first time stamp)
            if step_m > self.v_limit * passed * self.period + self.count_m:
                self._latch(FAULT_IMPLAUSIBLE, k, t_wall)
                return False
            if spans > 0.0 and spans != 1.0:
                # the backward-difference velocity assumes one period since the previous
                # reading; rescale the difference to the periods that really passed
                sens_s[S_PREVIOUS] = raw[RAW_POSITION] - (raw[RAW_POSITION] - prior_x) / spans
        self.last_reading_time = when
        self.last_fresh_k = k
        self.last_fresh_ns = start
        return True  # conditioned and stepped in _command's one compiled call

    def _command(self, k: int, t_nom: float, t_wall: float, fresh: bool, missed: int) -> float:
        """Steps 3 (the compiled part) and 4: one compiled call conditions the fresh
        readings, evaluates the environment, steps the law and runs the safety stage
        (:func:`.live_tick.live_step`); then the duty is written (zero force first on a
        fault)."""
        control = self.views.control
        safety = self.safety
        driver = self.driver
        was = safety[S_FAULT]
        clamped = safety[S_CLAMPED]
        duty = live_step(self.kernel, self.packed, self.cstate, self.table, self.env_start,
                         self.sens_p, self.sens_s, t_nom, t_wall, self.raw, self.meas,
                         self.out, self.limits, safety, 1 if fresh else 0, missed,
                         1 if control[C["estop"]] else 0, self.truth, self.has_truth,
                         self.forces)
        if self.has_truth:
            self.row[self.i_true[5]] = self.forces[TRUE_FORCE]
        run = int(safety[S_MISSED])
        if run > self.missed_run_max:
            self.missed_run_max = run
            control[C["missed_run_max"]] = run
        if safety[S_FAULT] != was and safety[S_FAULT] != FAULT_NONE:
            driver.zero()
            self.n_faults = _log_fault(self.views.faults, control, self.n_faults, t_wall, k,
                                       safety[S_FAULT])
        elif safety[S_FAULT] == FAULT_NONE and control[C["fault"]] != 0:
            control[C["fault"]] = 0
        if safety[S_FAULT] == FAULT_NONE:
            scale = safety[S_SCALE]
            if not self.ramped and scale >= 1.0:
                self.ramped = True
            if self.ramped:
                self.after_ramp += 1
                if scale < 1.0:
                    self.scaled_down += 1
                # the law asked for more than the drive makes: a duty beyond the PWM's
                # +-1, or one the force limit clipped (the device rendered less than asked)
                if abs(self.out[0]) > 1.0 or safety[S_CLAMPED] > clamped:
                    self.saturated += 1
        try:
            driver.write(duty)
        except Exception:
            duty = 0.0
            self._latch(FAULT_DRIVER, k, t_wall)
            driver.zero()
        self.last_duty = duty
        return duty

    def _publish(self, k: int, t_nom: float, t_wall: float, start: int, fresh: bool,
                 duty: float) -> None:
        """Step 5: the tick's row, published whole."""
        row = self.row
        col = self.col
        meas = self.meas
        safety = self.safety
        views = self.views
        control = views.control
        row[col["time_s"]] = t_nom
        row[col["wall_time_s"]] = t_wall
        row[col["measured_position_m"]] = meas[POSITION]
        row[col["measured_velocity_m_per_s"]] = meas[VELOCITY]
        row[col["measured_current_A"]] = meas[CURRENT]
        row[col["measured_force_N"]] = meas[FORCE]
        row[col["measured_environment_force_N"]] = self.forces[RENDERED_FORCE]
        row[col["controller.duty_command"]] = self.out[0]
        row[col["duty_commanded"]] = duty
        row[col["force_scale"]] = safety[S_SCALE]
        row[col["fresh"]] = 1.0 if fresh else 0.0
        row[col["fault"]] = safety[S_FAULT]
        row[col["overruns"]] = self.overruns
        sim = self.sim
        if sim is not None:
            row[self.i_true[3]] = sim.hand_force_N
            row[self.i_true[4]] = sim.hand_position
        out = self.out
        for j, n in enumerate(self.internal):
            row[n] = out[j + 1]
        table = self.table
        for n, c, i in self.env_cols:
            row[i] = table[n, c]
        env_state = self.env_state
        for j, i in self.env_state_cols:
            row[i] = env_state[j]
        end = self.clock()
        self.end = end
        row[col["tick_duration_s"]] = (end - start) * 1e-9
        self.busy += end - start
        views.rows.publish(k, row)
        control[C["busy_ns"]] = self.busy
        control[C["elapsed_ns"]] = end - self.t0
        control[C["stale"]] = self.stale
        control[C["clamped"]] = int(safety[S_CLAMPED])
        control[C["after_ramp"]] = self.after_ramp
        control[C["scaled_down"]] = self.scaled_down
        control[C["saturated"]] = self.saturated

    def finish(self, stopped_by_signal: bool) -> dict:
        """After the last tick: zero the device; log an emergency stop that came with the
        stop request (after the last tick's safety stage had looked). It is booked at tick
        ``k``, the first tick the zeroing covers: the last tick done (``k - 1``) had
        already sent its command, so booking it there would claim a zero force that
        tick did not have (a Ctrl-C landing between a tick's safety stage and its end
        showed it: tests/test_live_cli.py)."""
        self.driver.zero()
        control = self.views.control
        if control[C["estop"]] and self.safety[S_FAULT] == FAULT_NONE:
            self.safety[S_FAULT] = FAULT_ESTOP
            _log_fault(self.views.faults, control, self.n_faults,
                       (self.clock() - self.t0) * 1e-9, self.k, FAULT_ESTOP)
        return {"ticks": self.k, "busy_ns": self.busy, "elapsed_ns": self.end - self.t0,
                "overruns": self.overruns, "stopped_by_signal": stopped_by_signal}


#: a device-reported duty this far from the commanded one is not the one commanded: a
#: link that carries the duty as float32 rounds it by up to 6e-8
DUTY_TOLERANCE = 1e-6


#: how often the loop looks whether the main process has begun to exit (ns)
PARENT_CHECK_NS = 1_000_000


def _run(config: LoopConfig, driver, views, stop_signal, conn, report,
         freeze_gc: bool = True, watch_parent: bool = True) -> dict:
    """The loop itself: wait for each deadline, then :meth:`LoopCore.tick` (``freeze_gc``
    False only for bench/bench_rt.py's in-thread comparison, where the collector belongs
    to the whole process)."""
    core = LoopCore(config, driver, views)
    core.warm()
    views.rows.rows[:] = 0.0  # touch every page of the ring now, not mid-run
    views.histogram[:] = 0
    if not _send(conn, ("ready", report)):
        raise _ParentGone
    # what the device sent while the loop started is old by now: drop it, so that the
    # first tick's reading is a fresh one (or none, which the watchdog then times)
    driver.read(np.zeros(RAW_SIZE))
    if freeze_gc:
        gc.collect()
        gc.freeze()
        gc.disable()
    control = views.control
    control[C["state"]] = LOOP_RUNNING
    n_ticks = config.n_ticks
    wait_mode = config.wait_mode
    spin_ns = config.spin_ns
    c_stop = C["stop"]
    tick = core.tick
    # the main process's death, seen within PARENT_CHECK_NS of its start (the guard
    # thread's socket EOF comes only after the dead process's memory is freed)
    parent = ProcessWatch(os.getppid()) if watch_parent else None
    check_ns = max(PARENT_CHECK_NS, core.period_ns)
    t0 = time.perf_counter_ns()
    cpu0 = time.process_time_ns()
    core.begin(t0)
    checked = t0
    while not ((n_ticks and core.k >= n_ticks) or control[c_stop] or stop_signal[0]):
        tick(wait_until(core.deadline, wait_mode, spin_ns))
        if not core.k & 255:
            control[C["cpu_ns"]] = time.process_time_ns() - cpu0
        if parent is not None and core.end - checked >= check_ns:
            checked = core.end  # after the tick's work, inside the wait: costs no deadline
            if parent.exiting():
                stop_signal[0] = True
    result = core.finish(bool(stop_signal[0]))
    control[C["cpu_ns"]] = time.process_time_ns() - cpu0
    if parent is not None:
        parent.close()
    return result


def _log_fault(faults, control, n_faults: int, t_wall: float, k: int, code: float) -> int:
    """Append a fault to the shared log; return the new count."""
    if n_faults < faults.shape[0]:
        faults[n_faults, 0] = t_wall
        faults[n_faults, 1] = k
        faults[n_faults, 2] = code
    n_faults += 1
    control[C["faults"]] = n_faults
    control[C["fault"]] = int(code)
    return n_faults


def main(argv: list[str] | None = None) -> int:
    """``python -m hapticlab.runtime.loop FD``: the loop's process, made by :mod:`.live`.

    ``FD`` is this end of a socket pair: the configuration comes in on it
    (pickled), the reports go out on it.
    """
    from multiprocessing.connection import Connection

    argv = sys.argv[1:] if argv is None else argv
    conn = Connection(int(argv[0]))
    try:
        config = conn.recv()
    except (EOFError, OSError):  # the main process died before it sent the configuration
        return 0
    loop_main(config, conn)
    return 0


if __name__ == "__main__":
    # no teardown of the loaded kernels once the run is over and reported (~0.5 s of CPU
    # that a test or a user waits through for the summary)
    from ..process_exit import exit_now

    exit_now(main())

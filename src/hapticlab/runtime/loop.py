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
3. ``fresh = driver.read(raw)``; when fresh, the sensors' conditioning
   (:func:`hapticlab.device.sensors.condition`, the offline engine's), the
   environment's force at the measured position and velocity with its dynamic
   objects as they stand at ``t_k`` (logged as ``environment_force_N``, before the
   law advances them: for an impedance law exactly the force it renders; an
   admittance law evaluates its environment at its virtual model's position),
   and the control law (``Controller.kernel``, the offline engine's) run;
4. the safety stage (:func:`.safety.safety_step`) gives the duty;
   ``driver.write(duty)``;
5. the tick's row is published (:class:`.shared.RowRing`).

On the way out (the run's end, a stop request, SIGTERM, the main process
dying, or an error) the device is zeroed first.
"""

from __future__ import annotations

import ctypes
import gc
import os
import signal
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..controllers.base import Controller
from ..device.sensors import (
    CURRENT,
    FORCE,
    MEASUREMENT_SIZE,
    POSITION,
    SENSOR_STATE_SIZE,
    VELOCITY,
    condition,
    pack_sensors,
)
from ..device.sensors import SENSOR_STATE_PREVIOUS_POSITION as S_PREVIOUS
from ..device.sensors import SENSOR_STATE_STARTED as S_STARTED
from ..environment import ENV_STATE_PER_ROW, environment_force
from ..errors import HapticlabError
from .clock import wait_until
from .driver import RAW_POSITION, RAW_SIZE
from .drivers import DeviceURL, make_driver
from .layout import TickLayout
from .safety import (
    FAULT_DRIVER,
    FAULT_ESTOP,
    FAULT_NONE,
    S_CLAMPED,
    S_FAULT,
    S_SCALE,
    SafetyLimits,
    clear_fault,
    initial_safety_state,
    safety_step,
)
from .shared import HISTOGRAM_BINS, LOOP_ENDED, LOOP_RUNNING, C, I, SharedBlock

PR_SET_TIMERSLACK = 29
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


def loop_main(config: LoopConfig, conn) -> None:
    """The loop process's entry point; reports on ``conn``: ready/error, then done."""
    stop_signal = [False]
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process handles Ctrl-C

    def on_term(signum, frame):
        stop_signal[0] = True

    signal.signal(signal.SIGTERM, on_term)
    guard = _Guard(stop_signal, conn)
    try:
        views = config.shared.views()
    except (OSError, ValueError) as err:  # not the layout this process expects
        conn.send(("error", f"the haptic loop could not map its shared memory: {err}"))
        return
    driver = None
    report: dict = {}
    try:
        driver = make_driver(config.device_url, config.scenario, config.period)
        guard.driver = driver
        driver.open()
        ctrl = config.controller
        if ctrl.needs_force_sensor and not driver.has_force_sensor:
            raise HapticlabError(
                f"controller.architecture = {ctrl.name!r} needs a force sensor, and the "
                f"device {config.device_url.text} has none")
        report = _isolate(config.cpu, config.realtime, config.wait_mode == "spin")
        report.update(_run(config, driver, views, stop_signal, conn, report))
    except HapticlabError as err:
        conn.send(("error", str(err)))
    except Exception as err:  # a defect: still zero the device, then report it
        conn.send(("error", f"the haptic loop failed: {type(err).__name__}: {err}"))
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
        try:
            conn.send(("done", report))
        except (OSError, BrokenPipeError):
            pass


def _run(config: LoopConfig, driver, views, stop_signal, conn, report,
         freeze_gc: bool = True) -> dict:
    """The loop itself (``freeze_gc`` False only for bench/bench_rt.py's in-thread
    comparison, where the collector belongs to the whole process)."""
    ctrl = config.controller
    period = config.period
    layout = config.layout
    kernel = ctrl.kernel
    device = ctrl.device
    sens_p = pack_sensors(device.encoder, device.current_sensor, device.force_sensor,
                          device.ratio, period)
    sens_s = np.zeros(SENSOR_STATE_SIZE)
    cstate = ctrl.initial_state()
    cstate0 = cstate.copy()
    # the environment's state: the tail of the controller's (a view, made once)
    env_state = cstate[cstate.size - ENV_STATE_PER_ROW * ctrl.environment_table.shape[0]:]
    out = np.zeros(ctrl.output_size)
    raw = np.zeros(RAW_SIZE)
    meas = np.zeros(MEASUREMENT_SIZE)
    meas[FORCE] = np.nan
    table = ctrl.environment_table.copy()
    packed_live = ctrl.packed.copy()
    packed = packed_live.view()
    packed.setflags(write=False)  # the kernel's signature takes read-only parameters
    limits = config.safety.pack(device, driver.has_force_sensor, driver.has_current_sensor)
    safety = initial_safety_state()
    # scene ramps: from, delta and the target, preallocated
    table_from, table_to, table_delta = table.copy(), table.copy(), np.zeros_like(table)
    packed_from, packed_to, packed_delta = (packed_live.copy(), packed_live.copy(),
                                            np.zeros_like(packed_live))
    ramp_ticks = 0
    ramp_done = 0

    control = views.control
    hist = views.histogram
    faults = views.faults
    mailbox = views.mailbox
    rows = views.rows
    inputs = views.inputs
    i_hand_active, i_hand_target = I["hand_active"], I["hand_target_m"]
    nan = float("nan")
    row = np.zeros(layout.size)
    col = {name: n for n, name in enumerate(layout.columns)}
    i_time, i_wall, i_dur = col["time_s"], col["wall_time_s"], col["tick_duration_s"]
    i_pos, i_vel, i_cur, i_force = (col["position_m"], col["velocity_m_per_s"],
                                    col["current_A"], col["force_N"])
    i_env, i_law, i_duty = col["environment_force_N"], col["duty_controller"], col["duty"]
    i_scale, i_fresh, i_fault, i_over = (col["force_scale"], col["fresh"], col["fault"],
                                         col["overruns"])
    sim = getattr(driver, "sim", None)
    i_true = [col[n] for n in ("true_position_m", "true_velocity_m_per_s", "true_current_A",
                               "hand_force_N", "hand_position_m")]
    for n in i_true:
        row[n] = np.nan
    internal = [col[f"controller.{n}"] for n in ctrl.internal_signals]
    env_cols = [(n, c, col[name]) for name, where, n, c
                in ctrl.environment.recorded_columns() if where == "table"]
    env_state_cols = [(ENV_STATE_PER_ROW * n + j, col[name]) for name, where, n, j
                      in ctrl.environment.recorded_columns() if where == "state"]
    env_now = 0.0

    # warm every compiled kernel on copies, before the clock starts
    condition(sens_p, sens_s.copy(), 0.0, np.zeros(RAW_SIZE), meas.copy())
    kernel(packed, cstate.copy(), table.copy(), meas.copy(), out.copy())
    safety_step(limits, initial_safety_state(), 0.0, 0.0, 1, meas, raw, 0.0, 0, 0)
    environment_force(table, env_state.copy(), 0.0, 0.0)
    clear_fault(initial_safety_state(), 0.0)
    driver.warm()
    views.rows.rows[:] = 0.0  # touch every page of the ring now, not mid-run
    views.histogram[:] = 0

    conn.send(("ready", report))
    # what the device sent while the loop started is old by now: drop it, so that the
    # first tick's reading is a fresh one (or none, which the watchdog then times)
    driver.read(np.zeros(RAW_SIZE))
    if freeze_gc:
        gc.collect()
        gc.freeze()
        gc.disable()
    control[C["state"]] = LOOP_RUNNING
    period_ns = int(round(period * 1e9))
    late_ns = period_ns + period_ns // 2
    n_ticks = config.n_ticks
    wait_mode = config.wait_mode
    spin_ns = config.spin_ns
    now_ns = time.perf_counter_ns
    t0 = now_ns()
    cpu0 = time.process_time_ns()
    deadline = t0
    previous = t0  # the previous tick's start (ns)
    clears_seen = int(control[C["clear"]])
    n_faults = 0
    overruns = 0
    stale = 0
    busy = 0
    max_dev = 0
    duty = 0.0
    last_fresh_k = -1
    last_reading_time = float("nan")
    k = 0
    end = t0
    c_estop, c_stop, c_clear = C["estop"], C["stop"], C["clear"]
    while True:
        if (n_ticks and k >= n_ticks) or control[c_stop] or stop_signal[0]:
            break
        start = wait_until(deadline, wait_mode, spin_ns)
        gap = start - previous
        overrun = 0
        if k > 0:
            dev = abs(gap - period_ns)
            b = dev // 1000
            hist[b if b < HISTOGRAM_BINS else HISTOGRAM_BINS - 1] += 1
            if dev > max_dev:
                max_dev = dev
                control[C["max_deviation_ns"]] = dev
            if gap > late_ns:
                overrun = 1
                overruns += 1
                control[C["overruns"]] = overruns
        previous = start
        deadline += period_ns
        if start - deadline > period_ns:
            deadline = start + period_ns  # hopelessly late: re-base, do not burst
        t_nom = k * period
        t_wall = (start - t0) * 1e-9

        # 2. scene changes, applied atomically and ramped
        if mailbox.pending():
            table_from[:] = table
            packed_from[:] = packed_live
            ramp_s = mailbox.take(table_to, packed_to)
            np.subtract(table_to, table_from, out=table_delta)
            np.subtract(packed_to, packed_from, out=packed_delta)
            ramp_ticks = max(1, int(round(ramp_s / period)))
            ramp_done = 0
        if ramp_done < ramp_ticks:
            ramp_done += 1
            if ramp_done == ramp_ticks:
                table[:] = table_to
                packed_live[:] = packed_to
            else:
                a = ramp_done / ramp_ticks
                np.multiply(table_delta, a, out=table)
                np.add(table, table_from, out=table)
                np.multiply(packed_delta, a, out=packed_live)
                np.add(packed_live, packed_from, out=packed_live)

        # 3. read, condition, control
        if sim is not None:
            # the hand's target where a view dragged it (NaN: the scenario's motion)
            sim.hand_request = inputs[i_hand_target] if inputs[i_hand_active] else nan
            row[i_true[0]] = sim.z[0]
            row[i_true[1]] = sim.z[1]
            row[i_true[2]] = sim.z[2]
        # a request to clear a latched fault, taken before this tick's readings
        if control[c_clear] != clears_seen:
            clears_seen = int(control[c_clear])
            if safety[S_FAULT] != 0.0 and not control[c_estop]:
                clear_fault(safety, t_nom)
                cstate[:] = cstate0  # a law's integrators restart with the force
                sens_s[:] = 0.0      # and the filters, which may hold the NaN that faulted
        was = safety[S_FAULT]
        try:
            fresh = driver.read(raw)
        except Exception:
            fresh = False
            if safety[S_FAULT] == 0.0:
                safety[S_FAULT] = FAULT_DRIVER
        if fresh:
            # the backward-difference velocity assumes one period since the previous
            # reading; after skipped readings (or a burst) rescale the difference to the
            # periods that really passed: by the device's clock where it tells, else ticks
            when = driver.reading_time_s
            spans = ((when - last_reading_time) / period if when == when
                     else float(k - last_fresh_k))
            if sens_s[S_STARTED] > 0.0 and spans > 0.0 and spans != 1.0:
                prior_x = sens_s[S_PREVIOUS]
                sens_s[S_PREVIOUS] = raw[RAW_POSITION] - (raw[RAW_POSITION] - prior_x) / spans
            last_reading_time = when
            last_fresh_k = k
            condition(sens_p, sens_s, t_nom, raw, meas)
            env_now = environment_force(table, env_state, meas[POSITION], meas[VELOCITY])
            kernel(packed, cstate, table, meas, out)
        else:
            stale += 1  # the command is held, and so is the logged environment force
        # 4. safety, command
        duty = safety_step(limits, safety, t_nom, t_wall, 1 if fresh else 0, meas, raw,
                           out[0], overrun, 1 if control[c_estop] else 0)
        if safety[S_FAULT] != was and safety[S_FAULT] != FAULT_NONE:
            n_faults = _log_fault(faults, control, n_faults, t_wall, k, safety[S_FAULT])
            driver.zero()
        elif safety[S_FAULT] == FAULT_NONE and control[C["fault"]] != 0:
            control[C["fault"]] = 0
        try:
            driver.write(duty)
        except Exception:
            duty = 0.0
            if safety[S_FAULT] == 0.0:
                safety[S_FAULT] = FAULT_DRIVER
                n_faults = _log_fault(faults, control, n_faults, t_wall, k, FAULT_DRIVER)
            driver.zero()
        # 5. publish the tick's row
        row[i_time] = t_nom
        row[i_wall] = t_wall
        row[i_pos] = meas[POSITION]
        row[i_vel] = meas[VELOCITY]
        row[i_cur] = meas[CURRENT]
        row[i_force] = meas[FORCE]
        row[i_env] = env_now
        row[i_law] = out[0]
        row[i_duty] = duty
        row[i_scale] = safety[S_SCALE]
        row[i_fresh] = 1.0 if fresh else 0.0
        row[i_fault] = safety[S_FAULT]
        row[i_over] = overruns
        if sim is not None:
            row[i_true[3]] = sim.hand_force_N
            row[i_true[4]] = sim.hand_position
        for j, n in enumerate(internal):
            row[n] = out[j + 1]
        for n, c, i in env_cols:
            row[i] = table[n, c]
        for j, i in env_state_cols:
            row[i] = env_state[j]
        end = now_ns()
        row[i_dur] = (end - start) * 1e-9
        busy += end - start
        rows.publish(k, row)
        control[C["busy_ns"]] = busy
        control[C["elapsed_ns"]] = end - t0
        control[C["stale"]] = stale
        control[C["clamped"]] = int(safety[S_CLAMPED])
        if not k & 255:
            control[C["cpu_ns"]] = time.process_time_ns() - cpu0
        k += 1
    driver.zero()
    if control[c_estop] and safety[S_FAULT] == FAULT_NONE:
        # an emergency stop that arrived with the stop request, after this tick's safety
        # stage had looked: the device is zeroed above; the stop is logged all the same
        safety[S_FAULT] = FAULT_ESTOP
        _log_fault(faults, control, n_faults, (now_ns() - t0) * 1e-9, max(k - 1, 0),
                   FAULT_ESTOP)
    control[C["cpu_ns"]] = time.process_time_ns() - cpu0
    return {"ticks": k, "busy_ns": busy, "elapsed_ns": end - t0, "overruns": overruns,
            "stopped_by_signal": bool(stop_signal[0])}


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
    import sys
    from multiprocessing.connection import Connection

    argv = sys.argv[1:] if argv is None else argv
    conn = Connection(int(argv[0]))
    config = conn.recv()
    loop_main(config, conn)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The live haptic loop against the simulated device: same numbers as offline, and safe.

Each test runs the real loop process (hapticlab.runtime.loop) at 1 kHz. Nothing is
timed: the simulated plant advances one period per tick whatever the wall clock
does, a run of missed deadlines is no fault (``max_missed``) where a figure must not
depend on the machine's load, and safety figures are checked tick by tick in the rows.
References: the offline engine (its own compiled loop), the ramp's closed form,
and the fault rules of hapticlab.runtime.safety.
"""

import dataclasses
import os
import threading
from pathlib import Path

import numpy as np
import pytest
from live_support import wait_for_tick

from hapticlab.engine import simulate
from hapticlab.errors import ParameterError
from hapticlab.runtime.live import LiveRun
from hapticlab.runtime.safety import SafetyLimits
from hapticlab.scenario import load_scenario

HERE = Path(__file__).parent
EXAMPLES = HERE.parent / "examples"
STABLE_WALL = EXAMPLES / "wall_fast_current_filter.toml"
# a loaded machine's stalls (20 missed periods are a fault by default) must not fault a
# test that compares numbers: the simulated plant runs one period per tick whatever
HOLD = SafetyLimits(max_missed=1_000_000)


@pytest.fixture
def test_drivers(monkeypatch):
    """Put tests/ on the loop process's path, for python:live_drivers:CLASS."""
    path = os.environ.get("PYTHONPATH", "")
    monkeypatch.setenv("PYTHONPATH", str(HERE) + (os.pathsep + path if path else ""))


def test_live_sim_follows_the_offline_engine_exactly():
    scenario = load_scenario(STABLE_WALL)
    with LiveRun(scenario, duration=1.5, safety=HOLD, keep=True) as run:
        pass
    rows = run.rows()
    n = rows["tick"].size
    assert n == 1500 and run.summary["ticks"] == 1500
    assert np.array_equal(rows["tick"], np.arange(n))
    offline = simulate(scenario.device, scenario.controller(), scenario.operator,
                       dataclasses.replace(scenario.simulation, duration=1.5,
                                           force_ramp_time=HOLD.force_ramp_time))
    assert np.ptp(offline["position_m"]) > 1e-3  # it moves: the comparison has teeth
    assert np.max(np.abs(rows["position_m"] - offline["position_m"])) <= 1e-12
    assert np.max(np.abs(rows["measured_position_m"] - offline["measured_position_m"])) <= 1e-12
    # the safety stage holds the duty to the PWM's range, where the amplifier saturates
    assert np.max(np.abs(rows["duty_commanded"] - offline["duty_applied"])) <= 1e-12
    assert np.max(np.abs(rows["measured_force_N"] - offline["measured_force_N"])) <= 1e-9


def test_force_ramps_up_on_start_as_t_over_ramp_time():
    scenario = load_scenario(STABLE_WALL)
    ramp = 0.25
    with LiveRun(scenario, duration=0.5, safety=SafetyLimits(force_ramp_time=ramp,
                                                               max_missed=1_000_000),
                 keep=True) as run:
        pass
    rows = run.rows()
    t = rows["time_s"]
    expected = np.clip(rows["controller.duty_command"], -1, 1) * np.minimum(1.0, t / ramp)
    assert np.max(np.abs(rows["duty_commanded"] - expected)) <= 1e-15
    assert np.max(np.abs(rows["controller.duty_command"][:250])) > 0  # something was ramped
    assert rows["force_scale"][0] == 0.0 and rows["force_scale"][-1] == 1.0


def test_nan_in_the_force_sensor_faults_and_zeroes(test_drivers):
    from live_drivers import FAULT_TICK

    scenario = load_scenario(STABLE_WALL)
    with LiveRun(scenario, device="python:live_drivers:NanForceDriver", duration=0.6,
                 safety=HOLD, keep=True) as run:
        pass
    rows = run.rows()
    faults = run.summary["faults"]
    assert len(faults) == 1 and "NaN" in faults[0]["cause"]
    assert faults[0]["tick"] == FAULT_TICK
    assert np.all(rows["duty_commanded"][FAULT_TICK:] == 0.0)
    assert np.all(rows["duty_commanded"][200:FAULT_TICK] != 0.0)
    assert np.all(rows["fault"][FAULT_TICK:] > 0) and np.all(rows["fault"][:FAULT_TICK] == 0)
    assert any("fault" in w for w in run.summary["warnings"])


def test_watchdog_zeroes_when_data_stops_and_never_uses_stale_data(test_drivers):
    from live_drivers import FAULT_TICK

    scenario = load_scenario(STABLE_WALL)
    watchdog = 0.005
    with LiveRun(scenario, device="python:live_drivers:SilentDriver", duration=0.6,
                 safety=SafetyLimits(watchdog=watchdog, max_missed=1_000_000),
                 keep=True) as run:
        pass
    rows = run.rows()
    faults = run.summary["faults"]
    assert len(faults) == 1 and faults[0]["cause"].startswith("watchdog")
    k = faults[0]["tick"]
    last_fresh = FAULT_TICK - 1
    assert rows["fresh"][last_fresh] == 1 and np.all(rows["fresh"][FAULT_TICK:] == 0)
    # it trips only once the data is older than the watchdog time, never before
    assert rows["wall_time_s"][k] - rows["wall_time_s"][last_fresh] > watchdog
    assert rows["wall_time_s"][k - 1] - rows["wall_time_s"][last_fresh] <= watchdog
    # meanwhile the last command was held and the law not stepped with stale data
    assert np.all(rows["duty_commanded"][FAULT_TICK:k] == rows["duty_commanded"][last_fresh])
    law = rows["controller.duty_command"]
    assert np.all(law[FAULT_TICK:k] == law[last_fresh])
    assert np.all(rows["duty_commanded"][k:] == 0.0)
    assert run.summary["stale_ticks"] == 600 - FAULT_TICK


def test_emergency_stop_from_another_thread():
    scenario = load_scenario(STABLE_WALL)
    with LiveRun(scenario, duration=0.8, safety=HOLD, keep=True) as run:
        wait_for_tick(run, 300)
        stopper = threading.Thread(target=run.emergency_stop)
        stopper.start()
        stopper.join()
    rows = run.rows()
    faults = run.summary["faults"]
    assert len(faults) == 1 and faults[0]["cause"] == "emergency stop"
    assert np.all(rows["duty_commanded"][faults[0]["tick"]:] == 0.0)
    assert run.summary["ticks"] == 800  # the run goes on at zero force


def test_a_stiffness_change_is_ramped_never_stepped():
    scenario = load_scenario(STABLE_WALL)
    old, new, ramp = 1.0e6, 2.0e5, 0.1
    with LiveRun(scenario, duration=1.0, safety=HOLD, keep=True) as run:
        wait_for_tick(run, 200)
        run.set_object(0, stiffness=new, ramp_s=ramp)
    k = run.rows()["environment.0.stiffness_N_per_m"]
    changing = np.flatnonzero(np.diff(k))
    assert changing.size == 100  # 0.1 s at 1 kHz
    first = changing[0] + 1
    steps = np.diff(k[first - 1:first + 100])
    assert np.allclose(steps, (new - old) / 100, rtol=1e-9, atol=0)
    assert k[first - 1] == old and np.all(k[first + 99:] == new)
    other = run.rows()["environment.1.stiffness_N_per_m"]
    assert np.all(other == old)


def test_scene_changes_are_validated_before_they_reach_the_loop():
    scenario = load_scenario(STABLE_WALL)
    with LiveRun(scenario, duration=0.3, safety=HOLD) as run:
        with pytest.raises(ParameterError, match="stiffness = -1"):
            run.set_object(0, stiffness=-1.0)
        with pytest.raises(ParameterError, match="object index 5"):
            run.set_object(5, stiffness=1.0)
        with pytest.raises(ParameterError, match="omega1"):
            run.set_params(omega1=-3.0)
    assert run.summary["faults"] == []


def test_the_summary_reports_timing_with_its_keys():
    scenario = load_scenario(STABLE_WALL)
    with LiveRun(scenario, duration=1.2, keep=True) as run:
        pass
    s = run.summary
    for key in ("ticks", "rate_hz", "jitter_us", "overruns", "cpu_load", "faults", "record",
                "measured_rate_hz"):
        assert key in s
    # the measured rate: the periods between the first tick's start and the last one's,
    # from the rows' own clocks (not a timing assertion: any rate passes)
    rows = run.rows()
    span = rows["wall_time_s"][-1] - rows["wall_time_s"][0]
    assert s["measured_rate_hz"] == pytest.approx((s["ticks"] - 1) / span, rel=1e-12)
    assert set(s["jitter_us"]) == {"p50", "p99", "p999", "max"}
    assert s["ticks"] == 1200 and s["rate_hz"] == 1000.0
    assert s["jitter_us"]["p50"] <= s["jitter_us"]["p99"] <= s["jitter_us"]["p999"]
    assert s["jitter_us"]["p999"] <= s["jitter_us"]["max"] + 1.0
    # CPU time over wall time, and the ticks' share of the wall time: fractions of one
    # core (how much of it the loop got depends on the machine's load, so no more)
    assert 0.0 < s["cpu_load"] <= 1.05
    assert 0.0 < s["work_share"] <= 1.0


def _law_outputs(ctrl, rows, packed_at):
    """The law's command at every tick, stepped here from the recorded measurements
    with the packed parameters ``packed_at(k)`` (a second run of the kernel, outside
    the loop)."""
    state = ctrl.initial_state()
    out = np.zeros(ctrl.output_size)
    table = ctrl.environment_table.copy()
    duty = np.empty(rows["tick"].size)
    for k in range(duty.size):
        meas = np.array([rows["time_s"][k], rows["measured_position_m"][k],
                         rows["measured_velocity_m_per_s"][k], rows["measured_current_A"][k],
                         rows["measured_force_N"][k]])
        p = packed_at(k)
        p.setflags(write=False)
        ctrl.kernel(p, state, table, meas, out)
        duty[k] = out[0]
    return duty


def test_a_gain_change_is_ramped_never_stepped():
    scenario = load_scenario(STABLE_WALL)
    ramp_ticks = 100
    with LiveRun(scenario, duration=1.0, safety=HOLD, keep=True) as run:
        old = run.controller
        wait_for_tick(run, 300)
        run.set_params(omega1=200.0, ramp_s=ramp_ticks / 1000)
        new = run.controller
    rows = run.rows()
    recorded = rows["controller.duty_command"]
    p_old, p_new = old.packed.copy(), new.packed.copy()
    assert not np.array_equal(p_old, p_new)
    # where the loop took the change: the first tick the old gains no longer explain
    unchanged = _law_outputs(old, rows, lambda k: p_old.copy())
    start = int(np.flatnonzero(np.abs(unchanged - recorded) > 1e-12)[0])
    assert start >= 300

    def ramped(k):
        a = min(1.0, max(0.0, (k - start + 1) / ramp_ticks))
        return p_new.copy() if a == 1.0 else p_old + (p_new - p_old) * a

    assert np.max(np.abs(_law_outputs(old, rows, ramped) - recorded)) <= 1e-12
    # and a step at that tick does not explain the run: the test can tell them apart
    stepped = _law_outputs(old, rows, lambda k: (p_new if k >= start else p_old).copy())
    assert np.max(np.abs(stepped - recorded)) > 1e-9


def test_the_velocity_after_skipped_readings_spans_the_time_that_passed(test_drivers):
    scenario = load_scenario(STABLE_WALL)
    assert scenario.device.encoder.velocity_filter_cutoff == 0  # a plain backward difference
    with LiveRun(scenario, device="python:live_drivers:SkippingDriver", duration=0.4,
                 safety=SafetyLimits(watchdog=0.1, max_missed=1_000_000),
                 keep=True) as run:
        pass
    rows = run.rows()
    fresh = np.flatnonzero(rows["fresh"] == 1)
    assert np.array_equal(fresh, np.arange(0, 400, 2))
    x, v = rows["measured_position_m"], rows["measured_velocity_m_per_s"]
    k = fresh[1:]
    expected = (x[k] - x[k - 2]) / (2 * run.period)
    assert np.ptp(expected) > 0  # it moves
    assert np.allclose(v[k], expected, rtol=1e-9, atol=1e-12)
    # and the timing figures stay sane: no period can deviate by more than the whole run
    # (the rescaling once overwrote the loop's clock and made every tick an overrun)
    assert run.summary["jitter_us"]["max"] < 0.4e6
    assert run.summary["overruns"] < 400


def test_a_driver_failure_is_a_logged_fault_and_zero_force(test_drivers):
    from live_drivers import FAULT_TICK

    with LiveRun(load_scenario(STABLE_WALL), device="python:live_drivers:RaisingDriver",
                 duration=0.6, safety=HOLD, keep=True) as run:
        pass
    faults = run.summary["faults"]
    assert [f["cause"] for f in faults] == ["the device driver failed"]
    assert faults[0]["tick"] == FAULT_TICK
    assert np.all(run.rows()["duty_commanded"][FAULT_TICK:] == 0.0)


@pytest.mark.parametrize("at_tick", [150, 333])
def test_an_emergency_stop_together_with_stop_is_always_logged(at_tick):
    with LiveRun(load_scenario(STABLE_WALL), duration=5.0, safety=HOLD, keep=True) as run:
        wait_for_tick(run, at_tick)
        run.emergency_stop()
        run.stop()  # at once: the loop may end before its safety stage sees the e-stop
    assert [f["cause"] for f in run.summary["faults"]] == ["emergency stop"]
    # booked at the first tick the zero covers (runtime/loop.py, LoopCore.finish): a row
    # the loop's safety stage zeroed, or, when the stop came after the last tick's safety
    # stage had looked, the tick after the last row (finish's zeroing); no row from that
    # tick on drives the device. (This once asserted the booking at or before the last
    # row, the old booking's rule: a clean-clone run met the stop after the last look)
    rows = run.rows()
    booked = run.summary["faults"][0]["tick"]
    assert booked <= rows["tick"][-1] + 1, (booked, rows["tick"][-1])
    assert np.all(rows["duty_commanded"][rows["tick"] >= booked] == 0.0)


def test_a_fault_from_one_nan_reading_can_be_cleared(test_drivers):
    from live_drivers import FAULT_TICK

    ramp = 0.05
    with LiveRun(load_scenario(STABLE_WALL), device="python:live_drivers:NanOnceDriver",
                 duration=1.0, keep=True,
                 safety=SafetyLimits(force_ramp_time=ramp, max_missed=1_000_000)) as run:
        wait_for_tick(run, FAULT_TICK + 100)
        run.clear_fault()
    rows = run.rows()
    faults = run.summary["faults"]
    assert len(faults) == 1 and faults[0]["tick"] == FAULT_TICK
    cleared = int(np.flatnonzero(rows["fault"][FAULT_TICK:] == 0)[0]) + FAULT_TICK
    assert np.all(rows["fault"][cleared:] == 0)            # it does not come back
    assert np.all(np.isfinite(rows["measured_force_N"][cleared:]))  # the filter lost the NaN
    # force returns through the ramp-up from zero, then at full scale
    scale = rows["force_scale"][cleared:]
    assert scale[0] == 0.0 and scale[-1] == 1.0
    assert np.all(np.diff(scale[:int(ramp * 1000) + 2]) >= 0)


def test_a_driver_hung_in_a_call_is_ended_and_the_device_zeroed(test_drivers, tmp_path,
                                                                 monkeypatch):
    marker = tmp_path / "zeroed.txt"
    monkeypatch.setenv("HAPTICLAB_TEST_ZEROED", str(marker))
    run = LiveRun(load_scenario(STABLE_WALL), device="python:live_drivers:HangingDriver",
                  duration=30.0, safety=HOLD).start()
    summary = run.wait(60)  # no tick for a second: the main process ends the loop
    assert summary["ticks"] < 30_000
    causes = [f["cause"] for f in summary["faults"]]
    assert any("was stuck and was killed" in c for c in causes), causes
    assert marker.read_text().startswith("zeroed at tick")  # the loop's guard zeroed it


def test_a_killed_loop_process_is_reported_as_a_fault():
    import signal as signals

    run = LiveRun(load_scenario(STABLE_WALL), duration=30.0, safety=HOLD).start()
    wait_for_tick(run, 200)
    run._proc.send_signal(signals.SIGKILL)
    summary = run.wait(60)
    causes = [f["cause"] for f in summary["faults"]]
    assert any("process died" in c and "the simulated device ended with it" in c
               for c in causes), causes


def test_the_api_refuses_calls_out_of_order():
    from hapticlab.errors import HapticlabError

    run = LiveRun(load_scenario(STABLE_WALL), duration=0.3, safety=HOLD)
    assert run.snapshot() is None
    with pytest.raises(HapticlabError, match="not started"):
        run.health()
    with pytest.raises(HapticlabError, match="not running"):
        run.set_object(0, stiffness=1e3)
    run.emergency_stop()  # before the start: the run starts stopped
    with run:
        pass
    assert [f["cause"] for f in run.summary["faults"]] == ["emergency stop"]
    assert run.summary["faults"][0]["tick"] == 0
    with pytest.raises(HapticlabError, match="not running"):
        run.set_object(0, stiffness=1e3)
    with pytest.raises(HapticlabError, match="started already"):
        run.start()


def test_a_delayed_law_with_the_start_ramp_runs_live_as_offline(tmp_path):
    delayed = tmp_path / "delayed.toml"
    delayed.write_text(STABLE_WALL.read_text().replace("[simulation]",
                                                       "[simulation]\ndelay = 1"))
    scenario = load_scenario(delayed)
    assert scenario.controller().delay == 1
    safety = SafetyLimits(force_ramp_time=0.2, max_missed=1_000_000)
    with LiveRun(scenario, duration=1.0, safety=safety, keep=True) as run:
        pass
    offline = simulate(scenario.device, scenario.controller(), scenario.operator,
                       dataclasses.replace(scenario.simulation, duration=1.0,
                                           force_ramp_time=0.2))
    assert np.max(np.abs(run.rows()["position_m"] - offline["position_m"])) <= 1e-12


def test_start_returns_after_the_first_tick():
    """Contract C3: the README's example reads a snapshot at once."""
    with LiveRun(load_scenario(STABLE_WALL), duration=0.3) as run:
        snap = run.snapshot()
        assert snap is not None and snap["tick"] >= 0
        assert run.wait_first_tick(timeout_s=1.0)["tick"] >= 0
        assert set(snap) == set(run.layout.columns)


def _host(tmp_path, marker, extra=""):
    """A host process holding a live run on the stamping driver, until it is killed."""
    script = tmp_path / "host.py"
    script.write_text(
        "import time\n"
        "from hapticlab.runtime.live import LiveRun\n"
        "from hapticlab.scenario import load_scenario\n"
        f"run = LiveRun(load_scenario({str(STABLE_WALL)!r}), duration=60.0,\n"
        "              device='python:live_drivers:StampingDriver').start()\n"
        f"{extra}"
        "time.sleep(120)\n")
    env = dict(os.environ, HAPTICLAB_TEST_ZEROED=str(marker))
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, str(script)], env=env)


def _wait_for(predicate, timeout=120.0):
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def test_the_loop_zeroes_the_device_soon_after_the_main_process_dies(test_drivers, tmp_path):
    """kill -9 of the main process: the loop's guard sees its socket close and the loop
    zeroes the device. Bounded generously here (0.5 s); bench/bench_rt.py gives the
    figure (under 10 ms)."""
    import signal as signals
    import time

    marker = tmp_path / "zeroed.txt"
    host = _host(tmp_path, marker)
    try:
        assert _wait_for(lambda: marker.exists() and "running" in marker.read_text())
        killed = time.monotonic_ns()
        host.send_signal(signals.SIGKILL)
        host.wait(10)
        assert _wait_for(lambda: len(marker.read_text().split()) > 1, timeout=10.0)
    finally:
        host.kill()
    zeroed = int(marker.read_text().split()[1])
    assert 0 < zeroed - killed < 0.5e9


def test_the_loop_sees_its_main_process_exit_even_while_its_socket_stays_open(
        test_drivers, tmp_path):
    """A process the host started holds the host's end of the socket, so the host's
    death closes nothing: the loop sees it in the host's /proc flags all the same."""
    import signal as signals

    marker = tmp_path / "zeroed.txt"
    holder = ("import subprocess\n"
              "held = subprocess.Popen(['sleep', '60'], pass_fds=(run._conn.fileno(),))\n"
              f"open({str(marker)!r}, 'a').write(f'holder {{held.pid}}\\n')\n")
    host = _host(tmp_path, marker, extra=holder)

    def lines():
        return marker.read_text().splitlines() if marker.exists() else []

    try:
        assert _wait_for(lambda: "running" in lines() and any(
            x.startswith("holder") for x in lines()))
        host.send_signal(signals.SIGKILL)
        host.wait(10)
        assert _wait_for(lambda: any(x.isdigit() for x in lines()), timeout=10.0)
    finally:
        host.kill()
        for x in lines():
            if x.startswith("holder"):
                os.kill(int(x.split()[1]), signals.SIGKILL)


def test_the_main_process_zeroes_the_device_through_its_guard_when_the_loop_dies(
        monkeypatch):
    """Contract C2: the moment the loop's process dies (kill -9: nothing in it runs), the
    main process calls the orphan guard's zero(), woken by the process's pidfd. The
    guard is a stand-in here (the sim device dies with the loop); the udp and serial
    drivers provide real ones. Bounded generously (0.5 s); bench/bench_rt.py gives the
    figure."""
    import signal as signals
    import time

    from hapticlab.runtime import drivers

    class Guard:
        pass_fds = ()
        driver_kwargs = {}
        zeroed = []
        closed = []
        threads = []

        def zero(self):
            self.zeroed.append(time.monotonic_ns())
            self.threads.append(threading.current_thread().name)

        def close(self):
            self.closed.append(True)

    monkeypatch.setattr(drivers, "orphan_guard", lambda url, scenario, period: Guard())
    run = LiveRun(load_scenario(STABLE_WALL), duration=30.0).start()
    wait_for_tick(run, 100)
    assert Guard.zeroed == []
    killed = time.monotonic_ns()
    run._proc.send_signal(signals.SIGKILL)
    summary = run.wait(60)
    assert len(Guard.zeroed) == 1 and Guard.closed == [True]
    # by the thread that waits on the loop's death, not the consumer's poll at its end
    assert Guard.threads == ["hapticlab-loop-death"]
    assert 0 < Guard.zeroed[0] - killed < 0.5e9
    assert 0.0 <= summary["orphan_zero_ms"] < 500.0


def test_a_main_process_gone_during_the_start_leaves_no_traceback(tmp_path):
    """The loop process is given its configuration, then its main process's end of the
    socket closes before the loop is ready: the loop zeroes and exits, and says nothing
    (formerly conn.send raised BrokenPipeError)."""
    import socket
    import subprocess
    import sys
    from multiprocessing.connection import Connection

    run = LiveRun(load_scenario(STABLE_WALL), duration=1.0, cpu=None)
    run._attach()
    try:
        mine, theirs = socket.socketpair()
        child = theirs.detach()
        proc = subprocess.Popen([sys.executable, "-m", "hapticlab.runtime.loop", str(child)],
                                pass_fds=(child,), stderr=subprocess.PIPE,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        os.close(child)
        conn = Connection(mine.detach())
        conn.send(run.loop_config())
        conn.close()
        _, err = proc.communicate(timeout=120)
    finally:
        run.shared.unlink()
    assert b"Traceback" not in err and b"BrokenPipe" not in err, err.decode()
    assert proc.returncode in (0, 3)  # done, or ended by its guard after the grace


def test_a_process_is_seen_exiting_as_a_zombie_and_once_reaped():
    """ProcessWatch reads /proc/PID/stat: a sleeping process is not exiting; killed and
    not yet reaped (a zombie, PF_EXITING set) it is; reaped (no such process) too."""
    import signal as signals
    import subprocess
    import sys
    import time

    from hapticlab.runtime.loop import ProcessWatch

    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    watch = ProcessWatch(proc.pid)
    try:
        assert watch.exiting() is False
        proc.send_signal(signals.SIGKILL)
        end = time.monotonic() + 10
        while not watch.exiting() and time.monotonic() < end:
            time.sleep(0.001)
        assert watch.exiting() is True
        # PF_EXITING is set first thing in do_exit, while the state may still be R (the
        # next test): a loaded machine showed R here once. Wait for the zombie itself,
        # then it is still seen exiting (not reaped yet: the pid is still ours)
        state = "R"
        while state != "Z" and time.monotonic() < end:
            with open(f"/proc/{proc.pid}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
            time.sleep(0.001)
        assert state == "Z"
        assert watch.exiting() is True
        proc.wait()
        assert watch.exiting() is True
    finally:
        proc.kill()
        proc.wait()
        watch.close()


def test_pf_exiting_in_the_flags_says_exiting_before_the_zombie():
    """proc(5): field 9 of /proc/PID/stat is the kernel's task flags; PF_EXITING
    (0x4, include/linux/sched.h) is set first thing in do_exit, while the state is
    still R or D and the memory not yet freed. A comm with ") " in it is skipped."""
    from hapticlab.runtime.loop import stat_says_exiting

    line = b"4242 (py) x) R 1 4242 4242 0 -1 %d 120 0 0 0 7 3 0 0 20 0 3 0 99 0 0"
    assert stat_says_exiting(line % 0x400040) is False
    assert stat_says_exiting(line % 0x400044) is True
    assert stat_says_exiting(line.replace(b") R ", b") Z ") % 0x400040) is True
    assert stat_says_exiting(b"") is True

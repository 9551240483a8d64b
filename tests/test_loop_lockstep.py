"""The haptic loop's tick, in lock step: the real :class:`LoopCore` against a driver
stepped by hand and a clock given by hand (tests/loop_harness.py), so that overruns,
stalls, stale ticks, faults, clears and what the device reports are tested in
milliseconds, tick by tick, with no process and no timing luck.

References: the rules of docs/runtime.md and hapticlab.runtime.safety written as
numbers (1.5 periods, the ramp's ``n T / T_r``, ``max_missed``, the velocity limit
times the time that passed plus one encoder count), an independent run of the
controller's own kernel from its initial state, and the offline engine.
"""

import math

import numpy as np
import pytest
from loop_harness import LockStep, with_wall

from hapticlab.runtime.driver import RAW_POSITION
from hapticlab.runtime.drivers.sim import SimDriver
from hapticlab.runtime.live import jitter_percentiles
from hapticlab.runtime.safety import (
    FAULT_DEADLINE,
    FAULT_DEVICE,
    FAULT_DRIVER,
    FAULT_IMPLAUSIBLE,
    FAULT_LIMIT_CYCLE,
    FAULT_NONE,
    FAULT_WATCHDOG,
    SafetyLimits,
)
from hapticlab.runtime.shared import C
from hapticlab.scenario import load_scenario

EXAMPLES = __import__("pathlib").Path(__file__).parent.parent / "examples"
STABLE_WALL = load_scenario(EXAMPLES / "wall_fast_current_filter.toml")


@pytest.fixture
def harness():
    made = []

    def make(scenario=STABLE_WALL, **kw):
        h = LockStep(scenario, **kw)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


class Scripted(SimDriver):
    """The simulated device, with what a test makes it do at given ticks."""

    def __init__(self, inner, on_read=None, on_write=None):
        super().__init__(inner.sim, inner.delay)
        self.on_read, self.on_write = on_read, on_write
        self.written = []

    def read(self, raw):
        fresh = super().read(raw)
        if self.on_read is not None:
            return self.on_read(self, raw, fresh)
        return fresh

    def write(self, duty):
        self.written.append(duty)
        if self.on_write is not None:
            self.on_write(self, duty)
        super().write(duty)


def scripted(h, **kw):
    d = Scripted(h.driver, **kw)
    h.driver = h.core.driver = d
    return d


# -- timing ---------------------------------------------------------------------------
@pytest.mark.parametrize("late, overrun", [(0.2, 0), (0.45, 0), (0.5, 0), (0.55, 1), (1.2, 1)])
def test_an_overrun_is_a_tick_more_than_one_and_a_half_periods_after_the_previous(
        harness, late, overrun):
    h = harness()
    h.step(n=10)
    h.step(late_s=late * h.period)
    assert h.run.views.control[C["overruns"]] == overrun
    assert h.drain()["overruns"][-1] == overrun


def test_after_a_stall_the_schedule_is_re_based_not_burst(harness):
    h = harness()
    h.step(n=10)
    due = h.core.deadline
    h.step(late_s=0.010)  # 10 periods late
    start = due + 10_000_000
    assert h.core.deadline == start + h.core.period_ns  # not due + T: no burst
    h.step(late_s=0.0)
    assert h.drain()["wall_time_s"][-1] == pytest.approx((start + 1_000_000) * 1e-9)


def test_a_late_tick_never_restarts_the_start_ramp(harness):
    h = harness()
    h.step(n=300)
    h.step(late_s=0.8e-3)  # one overrun after the ramp
    h.step(n=5)
    rows = h.drain()
    assert rows["overruns"][-1] == 1
    assert np.all(rows["force_scale"][200:] == 1.0)
    assert rows["fault"].max() == FAULT_NONE


def test_max_missed_consecutive_periods_fault_with_the_setting_and_the_hint(harness):
    h = harness(safety=SafetyLimits(max_missed=20))
    h.step(n=300)
    h.step_after(2e-3, n=9)    # two periods apart: one missed each
    h.step_after(1e-3)         # on time: the run ends
    h.step_after(2e-3, n=19)
    assert h.run.views.control[C["fault"]] == FAULT_NONE
    h.step_after(2e-3)         # the 20th in a row
    summary = h.summary()
    assert [f["tick"] for f in summary["faults"]] == [h.core.k - 1]
    cause = summary["faults"][0]["cause"]
    assert "20 or more consecutive periods" in cause and "--max-missed" in cause
    assert "--wait hybrid" in cause
    assert summary["missed_run_max"] == 20
    rows = h.drain()
    assert rows["duty_commanded"][-1] == 0.0 and rows["fault"][-1] == FAULT_DEADLINE


@pytest.mark.parametrize("periods, faults", [(20.4, False), (20.6, True)])
def test_a_stall_misses_the_periods_it_rounds_to(harness, periods, faults):
    """A tick 20.6 periods after the previous one missed round(20.6) - 1 = 20 periods:
    a fault at max_missed 20; after 20.4, 19 were missed: none."""
    h = harness(safety=SafetyLimits(max_missed=20))
    h.step(n=300)
    h.step_after(periods * h.period)
    assert (h.run.views.control[C["fault"]] == FAULT_DEADLINE) == faults
    assert h.summary()["missed_run_max"] == (20 if faults else 19)


def test_the_start_ramp_follows_the_rate(harness):
    """At 500 Hz the 0.2 s ramp is 100 ticks: scale n T / T_r (a ramp counted at 1 kHz
    would take 200)."""
    h = harness(rate_hz=500.0)
    h.step(n=150)
    scale = h.drain()["force_scale"]
    assert scale[50] == pytest.approx(50 * 0.002 / 0.2, rel=1e-12)
    assert scale[99] < 1.0 and scale[100] == 1.0


def test_the_start_ramp_never_advances_on_stale_ticks(harness):
    h = harness(safety=SafetyLimits(watchdog=1.0))
    scripted(h, on_read=lambda d, raw, fresh: fresh if not 50 <= d.sim.tick < 150 else False)
    h.step(n=200)
    rows = h.drain()
    scale, duty = rows["force_scale"], rows["duty_commanded"]
    assert np.all(scale[50:150] == scale[49])        # held, not ramped on stale data
    assert np.all(duty[50:150] == duty[49])
    assert scale[150] == pytest.approx(50 * h.period / 0.2, rel=1e-12)


# -- faults the loop latches ------------------------------------------------------------
def test_a_failing_write_is_a_latched_driver_fault_and_the_loop_stops_commanding(harness):
    h = harness()

    def fail(d, duty):
        if d.sim.tick == 250:
            raise OSError("the port is gone")

    d = scripted(h, on_write=fail)
    h.step(n=300)
    rows = h.drain()
    assert rows["fault"][250] == FAULT_DRIVER and rows["fault"][-1] == FAULT_DRIVER
    assert rows["duty_commanded"][250:].max() == 0.0 and rows["duty_commanded"][250:].min() == 0.0
    assert all(w == 0.0 for w in d.written[251:]) and any(w != 0.0 for w in d.written[:250])
    assert [f["cause"] for f in h.summary()["faults"]] == ["the device driver failed"]


def test_the_law_restarts_from_its_initial_state_when_a_fault_is_cleared(harness):
    """After the clear, the law's first output is that of the same controller run from
    its initial state on the same measurement (computed here by its own kernel): no
    integrator or virtual model carried over, so no jump on resume."""
    h = harness(scenario=load_scenario(EXAMPLES / "virtual_mass.toml"))
    h.step(n=400)
    d = scripted(h, on_read=lambda d, raw, fresh: (_ for _ in ()).throw(OSError("gone"))
                 if d.sim.tick == 400 else fresh)
    h.step(n=20)
    assert h.run.views.control[C["fault"]] == FAULT_DRIVER
    h.run.clear_fault()
    d.on_read = None
    h.step(n=1)
    ctrl = h.run.controller
    state = ctrl.initial_state()
    out = np.zeros(ctrl.output_size)
    meas = h.core.meas.copy()
    table = h.core.table.copy()
    ctrl.kernel(h.core.packed, state, table, meas, out)
    rows = h.drain()
    assert rows["controller.duty_command"][-1] == out[0]
    assert np.array_equal(h.core.cstate, state)


def test_a_device_reported_fault_is_latched_with_its_cause(harness):
    h = harness()

    def report(d, raw, fresh):
        if d.sim.tick == 260:
            d.device_fault = "the device's watchdog zeroed the command"
        return fresh

    scripted(h, on_read=report)
    h.step(n=300)
    rows = h.drain()
    assert rows["fault"][260] == FAULT_DEVICE
    assert np.all(rows["duty_commanded"][260:] == 0.0)
    summary = h.summary()
    assert summary["faults"][0]["cause"] == ("the device reported a fault: the device's "
                                             "watchdog zeroed the command")
    assert summary["faults"][0]["tick"] == 260


def test_every_tick_whose_applied_duty_was_not_the_commanded_one_is_marked(harness):
    h = harness()
    zeroed = {210, 211, 290}

    def report(d, raw, fresh):
        # the device says it held zero over the period that ended at these ticks
        d.duty_applied = 0.0 if d.sim.tick in zeroed else d.duty_applied
        return fresh

    scripted(h, on_read=report)
    h.step(n=300)
    rows = h.drain()
    marked = set(np.flatnonzero(rows["duty_mismatch"]).tolist())
    # a zero reported where the duty commanded the tick before was not zero
    assert marked == {k for k in zeroed if rows["duty_commanded"][k - 1] != 0.0} == zeroed
    assert np.all(rows["duty_applied_before"][[209, 212]] == rows["duty_commanded"][[208, 211]])
    assert rows["duty_applied_before"][0] == 0.0  # nothing was applied before the first tick
    summary = h.summary()
    assert summary["duty_mismatch_ticks"] == 3
    assert any("another duty than the one commanded" in w for w in summary["warnings"])


def test_a_device_that_says_which_command_it_applied_is_judged_against_that_one(harness):
    """Over a link the device applies each command a few ticks late and echoes which one
    (UDP v2's ``command_sequence``): compared with the duty of the tick before, every tick
    of a moving command would read as a mismatch; compared with the echoed command, only
    the tick where the device held something else does."""
    h = harness()
    lag = 3
    wrong = 250

    def report(d, raw, fresh):
        k = d.sim.tick
        if len(d.written) > lag:
            d.duty_commanded_for_applied = d.written[-1 - lag]
            d.duty_applied = d.duty_commanded_for_applied + (0.5 if k == wrong else 0.0)
        return fresh

    scripted(h, on_read=report)
    h.step(n=300)
    rows = h.drain()
    commanded = rows["duty_commanded"]
    assert np.count_nonzero(np.diff(commanded[200:300])) > 50  # the command moves
    assert set(np.flatnonzero(rows["duty_mismatch"]).tolist()) == {wrong}
    assert h.summary()["duty_mismatch_ticks"] == 1


def test_a_reading_that_jumps_farther_than_the_velocity_limit_allows_is_a_fault(harness):
    """A spoofed STATE: 5 mm in one period is 5 m/s, beyond the 2 m/s limit plus a count."""
    h = harness()

    def spoof(d, raw, fresh):
        if d.sim.tick >= 250:
            raw[RAW_POSITION] += 0.005
        return fresh

    scripted(h, on_read=spoof)
    h.step(n=300)
    rows = h.drain()
    assert rows["fault"][249] == FAULT_NONE and rows["fault"][250] == FAULT_IMPLAUSIBLE
    assert np.all(rows["duty_commanded"][250:] == 0.0)
    cause = h.summary()["faults"][0]["cause"]
    assert cause.startswith("implausible reading") and "2 m/s" in cause


def test_the_plausibility_bound_is_the_velocity_limit_over_the_time_that_passed(harness):
    """A 2 m/s limit allows 2 mm plus one encoder count over one period, 6 mm plus one
    count over three: the driver reports the previous reading plus exactly that much and
    half a count (passes) or a count and a half (faults)."""
    count = STABLE_WALL.device.ratio * 2 * math.pi / STABLE_WALL.device.encoder.counts_per_rev
    for allowed, gap in ((0.002, 0), (0.006, 2)):
        for extra, faults in ((0.5, False), (1.5, True)):
            h = harness(safety=SafetyLimits(watchdog=1.0))
            last = [0.0]

            def spoof(d, raw, fresh, gap=gap, jump=allowed + extra * count, last=last):
                if 250 <= d.sim.tick < 250 + gap:
                    return False
                if d.sim.tick == 250 + gap:
                    raw[RAW_POSITION] = last[0] + jump
                last[0] = raw[RAW_POSITION]
                return fresh

            scripted(h, on_read=spoof)
            h.step(n=260)
            fault = h.run.views.control[C["fault"]]
            assert (fault == FAULT_IMPLAUSIBLE) == faults, (allowed, extra)


def test_the_watchdog_fault_names_its_time_in_ms_and_what_to_try(harness):
    h = harness(safety=SafetyLimits(watchdog=0.005))
    scripted(h, on_read=lambda d, raw, fresh: fresh if d.sim.tick < 250 else False)
    h.step(n=260)
    cause = h.summary()["faults"][0]["cause"]
    assert "5 ms watchdog" in cause and "--watchdog" in cause and "--wait hybrid" in cause
    assert h.drain()["fault"][-1] == FAULT_WATCHDOG


# -- the summary tells what was rendered ----------------------------------------------
def test_overruns_beyond_a_thousandth_of_the_ticks_are_a_warning_with_the_hint(harness):
    h = harness()
    h.step(n=1000)
    h.step(late_s=0.8e-3)  # 1 overrun in 1001 ticks: within 0.1%
    assert not [w for w in h.summary()["warnings"] if "overruns" in w]
    h.step(n=500)
    h.step(late_s=0.8e-3)  # 2 in 1502: beyond
    summary = h.summary()
    said = [w for w in summary["warnings"] if "overruns" in w]
    assert said == ["2 overruns in 1502 ticks (0.13%, more than 0.1%): the loop ran late; "
                    "try --wait hybrid, or a quieter machine (fewer programs on its cores)"]
    assert summary["overrun_share"] == 2 / 1502


def test_one_deadline_event_per_overrun_however_often_the_consumer_drains(harness):
    h = harness()
    h.step(n=300)
    h.step(late_s=0.8e-3)
    for _ in range(5):
        h.step(n=10)
        h.drain()
    assert [e["tick"] for e in h.run._events if e["kind"] == "deadline"] == [300]


def test_a_force_scale_below_one_after_the_ramp_is_a_warning_with_its_share(harness):
    """A cleared fault ramps the force up again over 0.2 s: 200 of the ticks after the
    start ramp are scaled below 1."""
    h = harness()
    h.step(n=400)
    d = scripted(h, on_read=lambda d, raw, fresh: (_ for _ in ()).throw(OSError("gone"))
                 if d.sim.tick == 400 else fresh)
    h.step(n=5)
    d.on_read = None
    h.run.clear_fault()
    h.step(n=1595)
    summary = h.summary()
    after = 2000 - 200 - 5  # from the start ramp's end (tick 200) on, fault ticks left out
    assert summary["scaled_share"] == pytest.approx(200 / after, rel=1e-12)
    said = [w for w in summary["warnings"] if "force scale" in w]
    assert said and f"200 of the {after} ticks" in said[0] and "--wait hybrid" in said[0]


def test_the_former_policy_is_noticed_in_the_warnings(harness):
    h = harness(safety=SafetyLimits(missed_deadline="zero"))
    h.step(n=300)
    h.step(late_s=0.8e-3)
    h.step(n=5)
    rows = h.drain()
    assert np.all(rows["force_scale"][200:] == 1.0)  # acts as hold
    assert any("deprecated" in w for w in h.summary()["warnings"])


@pytest.mark.parametrize("periods, reported", [(99, None), (100, 1.0)])
def test_p99_needs_a_hundred_periods(periods, reported):
    hist = np.zeros(10, dtype=np.int64)
    hist[0] = periods
    jitter, warnings = jitter_percentiles(hist, 500)
    assert jitter["p99"] == reported
    assert bool([w for w in warnings if "p99:" in w]) == (reported is None)


# -- the issue's limit cycle, offline-equivalent -----------------------------------------
def test_the_issues_limit_cycle_at_1e7_n_per_m_is_a_fault_and_a_stable_wall_is_not(harness):
    """kth-ballscrew, examples/wall_fast_current_filter.toml with both walls at 1e7 N/m:
    live it settled into a limit cycle at full duty with no fault. Here the simulated
    device in lock step: a limit-cycle fault 0.5 s after the bouncing starts; at 1e5 N/m
    (stable) none."""
    stiff = with_wall(with_wall(STABLE_WALL, 1e7, 0), 1e7, 1)
    h = harness(scenario=stiff)
    h.step(n=4000)
    summary = h.summary()
    assert [f["cause"].split(":")[0] for f in summary["faults"]] == [
        "sustained saturated limit cycle"]
    rows = h.drain()
    k = summary["faults"][0]["tick"]
    assert rows["fault"][k] == FAULT_LIMIT_CYCLE
    assert np.all(rows["duty_commanded"][k:] == 0.0)
    # the cycle before it: the duty at its limit again and again, about 11 Hz
    at_limit = np.abs(rows["duty_commanded"][:k]) >= 1.0
    reaches = np.flatnonzero(np.diff(at_limit.astype(int)) == 1)
    assert 9.0 < 1.0 / (np.median(np.diff(reaches)) * h.period) < 13.0
    assert 0.5 <= (k - reaches[0]) * h.period < 0.7
    soft = harness(scenario=with_wall(with_wall(STABLE_WALL, 1e5, 0), 1e5, 1))
    soft.step(n=4000)
    assert soft.summary()["faults"] == []


def test_the_live_tick_is_the_offline_engines(harness):
    """The lock-step loop on the sim device against simulate(): the same plant, sensors
    and law, so the same numbers (the ramp's n T / T_r is the engine's t_k / T_r)."""
    import dataclasses

    from hapticlab.engine import simulate

    h = harness()
    h.step(n=600)
    rows = h.drain()
    sc = STABLE_WALL
    offline = simulate(sc.device, sc.controller(), sc.operator,
                       dataclasses.replace(sc.simulation, duration=0.6, force_ramp_time=0.2))
    for name in ("position_m", "measured_position_m", "duty_commanded",
                 "controller.duty_command", "hand_force_N", "environment_force_N"):
        assert np.max(np.abs(rows[name] - offline[name])) <= 1e-9, name


def test_the_jitter_histogram_bins_each_deviation_by_the_microsecond(harness):
    """docs/runtime.md: the loop keeps a histogram of the period deviations |gap - T| in
    1 us bins (shared.py: bins 0 to 100 ms, the last also holding all beyond); the first
    tick has no previous one and is not counted. 199 ticks on time, one 0.3 ms late (and
    the next on its deadline, so 0.3 ms early against it), then a stall whose gap is
    T + 100.001 ms (one bin past the last, the index a bound must catch): bins 0, 300
    and the last, with 199, 2 and 1, and a maximum of 100.001 ms."""
    h = harness()
    assert h.core.period_ns == 1_000_000
    h.step(n=200)
    h.step(late_s=0.3e-3)
    h.step()
    h.step_after(0.101001)
    hist = h.run.views.histogram
    assert int(hist.sum()) == 202  # 203 ticks, the first not counted
    assert {int(b): int(hist[b]) for b in np.flatnonzero(hist)} == {
        0: 199, 300: 2, len(hist) - 1: 1}
    assert len(hist) - 1 == 100_000
    assert h.run.views.control[C["max_deviation_ns"]] == 100_001_000


def test_a_full_fault_log_keeps_counting_and_the_loop_keeps_zeroing(harness):
    """The shared fault log holds FAULT_LOG_SIZE = 256 entries and texts (shared.py); the
    257th fault and later are counted, zero the device and latch, and the loop goes on:
    a device that reports a fault on every reading, cleared after every tick, 260 times."""
    h = harness()
    zeroes = []

    def report(d, raw, fresh):
        d.device_fault = "the device says no"
        return fresh

    d = scripted(h, on_read=report)
    d.zero = lambda: zeroes.append(h.core.k)
    for _ in range(260):
        h.step()
        h.run.views.control[C["clear"]] += 1
    assert h.run.views.control[C["faults"]] == 260
    assert zeroes == list(range(260))


def test_the_plausibility_bound_counts_the_time_by_the_devices_own_clock(harness):
    """Where the driver gives each reading's time (``reading_time_s``, the UDP STATE's),
    the time that passed is that clock's, not the loop's ticks (docs/runtime.md): a
    device clock 3 periods on between two consecutive ticks allows 6 mm plus one count
    (a jump of 6 mm and half a count passes); one period on after two stale ticks allows
    2 mm plus one count (2 mm and a count and a half faults); 1.5 periods allow 3 mm plus
    a count; less than a period (half of one) allows a whole period's 2 mm plus a count,
    no more. A reading found implausible is not used: its row is not fresh, and its
    fault is logged at the tick's wall time."""
    count = STABLE_WALL.device.ratio * 2 * math.pi / STABLE_WALL.device.encoder.counts_per_rev
    T = 0.001
    for stale, clock_gap, jump, faults in ((0, 3, 0.006 + 0.5 * count, False),
                                           (2, 1, 0.002 + 1.5 * count, True),
                                           (0, 1.5, 0.003 + 0.5 * count, False),
                                           (0, 0.5, 0.002 + 1.5 * count, True)):
        h = harness(safety=SafetyLimits(watchdog=1.0))
        last = [0.0, 0.0]

        def spoof(d, raw, fresh, stale=stale, clock_gap=clock_gap, jump=jump, last=last):
            k = d.sim.tick
            if 250 <= k < 250 + stale:
                return False
            d.reading_time_s = k * T
            if k == 250 + stale:
                raw[RAW_POSITION] = last[0] + jump
                d.reading_time_s = last[1] + clock_gap * T
            last[0], last[1] = raw[RAW_POSITION], d.reading_time_s
            return fresh

        scripted(h, on_read=spoof)
        h.step(n=260)
        fault = h.run.views.control[C["fault"]]
        assert (fault == FAULT_IMPLAUSIBLE) == faults, (stale, clock_gap)
        if faults:
            assert h.drain()["fresh"][250 + stale] == 0.0
            assert h.run.views.faults[0, 0] == pytest.approx((250 + stale) * T, abs=1e-12)


def test_a_clear_request_never_clears_an_emergency_stop(harness):
    """docs/runtime.md: an emergency stop stays until the run ends; a clear request
    while it is held leaves the fault, the zero duty, and the one fault logged (a clear
    that went through would be re-latched at once, as a second fault)."""
    from hapticlab.runtime.safety import FAULT_ESTOP

    h = harness()
    h.step(n=250)
    h.run.views.control[C["estop"]] = 1
    h.step(n=5)
    h.run.views.control[C["clear"]] += 1
    h.step(n=50)
    rows = h.drain()
    assert np.all(rows["fault"][250:] == FAULT_ESTOP)
    assert np.all(rows["duty_commanded"][250:] == 0.0)
    assert h.run.views.control[C["faults"]] == 1


def test_stale_ticks_are_counted_and_marked_and_a_failing_read_is_not_fresh(harness):
    """Each tick without fresh readings counts in ``stale_ticks`` and its row's ``fresh``
    is 0; a read that raises is a driver fault and not a fresh reading either. 7 stale
    ticks (watchdog 1 s), then one read that raises."""
    h = harness(safety=SafetyLimits(watchdog=1.0))

    def read(d, raw, fresh):
        if d.sim.tick == 280:
            raise OSError("the cable")
        return fresh if not 260 <= d.sim.tick < 267 else False

    scripted(h, on_read=read)
    h.step(n=300)
    rows = h.drain()
    assert h.run.views.control[C["stale"]] == 7 + 1
    assert np.flatnonzero(rows["fresh"] == 0.0).tolist() == [*range(260, 267), 280]
    assert rows["fault"][280] == FAULT_DRIVER


def test_a_mismatched_tick_is_marked_with_one_and_the_truth_columns_are_the_engines(harness):
    """docs/recording.md: ``duty_mismatch`` is 1 where the device's report is not the duty
    commanded, 0 elsewhere; the sim device's true velocity and current (the one
    vocabulary: as in simulate()'s file) are the offline engine's."""
    import dataclasses

    from hapticlab.engine import simulate

    h = harness()
    h.step(n=400)
    rows = h.drain()
    sc = STABLE_WALL
    offline = simulate(sc.device, sc.controller(), sc.operator,
                       dataclasses.replace(sc.simulation, duration=0.4, force_ramp_time=0.2))
    for name in ("velocity_m_per_s", "current_A"):
        assert np.max(np.abs(rows[name] - offline[name])) <= 1e-9, name
    h = harness()
    scripted(h, on_read=lambda d, raw, fresh: (setattr(d, "duty_applied", 0.5)
                                               if d.sim.tick == 270 else None) or fresh)
    h.step(n=300)
    marks = h.drain()["duty_mismatch"]
    assert marks[270] == 1.0 and set(np.unique(marks).tolist()) == {0.0, 1.0}


def test_the_velocity_after_stale_ticks_is_the_motion_over_the_time_that_passed(harness):
    """The backward difference assumes one period since the previous reading; after 2
    stale ticks 3 periods passed (no velocity filter on this device): a handle held
    still, then 3 mm on, reads 3 mm / 3 ms = 1 m/s (not 3 m/s, beyond the 2 m/s limit),
    and no fault; so do 2 mm after one stale tick and 10 mm after nine. With no stale
    tick, 1.5 mm in one period reads 1.5 m/s."""
    assert STABLE_WALL.device.encoder.velocity_filter_cutoff == 0.0
    for stale, jump, velocity in ((2, 0.003, 1.0), (1, 0.002, 1.0), (9, 0.010, 1.0),
                                  (0, 0.0015, 1.5)):
        h = harness(safety=SafetyLimits(watchdog=1.0))
        held = [None]

        def still(d, raw, fresh, stale=stale, jump=jump, held=held):
            k = d.sim.tick
            if k == 240:
                held[0] = raw[RAW_POSITION]
            if 250 <= k < 250 + stale:
                return False
            if k >= 240:
                raw[RAW_POSITION] = held[0] + (jump if k >= 250 + stale else 0.0)
            return fresh

        scripted(h, on_read=still)
        h.step(n=260)
        rows = h.drain()
        k = 250 + stale
        assert rows["measured_velocity_m_per_s"][k] == pytest.approx(velocity, rel=1e-9)
        assert rows["measured_velocity_m_per_s"][k - stale - 1] == 0.0
        assert rows["fault"].max() == FAULT_NONE


def test_the_published_fault_returns_to_none_once_a_fault_is_cleared(harness):
    """The control block's ``fault`` (what the view and the status line show) is the
    latched fault's code, and 0 again from the tick a clear request took effect."""
    h = harness()

    def report(d, raw, fresh):
        d.device_fault = "the device says no" if d.sim.tick == 260 else ""
        return fresh

    scripted(h, on_read=report)
    h.step(n=270)
    assert h.run.views.control[C["fault"]] == FAULT_DEVICE
    h.run.views.control[C["clear"]] += 1
    h.step(n=30)
    assert h.run.views.control[C["fault"]] == FAULT_NONE
    assert h.drain()["fault"][-1] == FAULT_NONE


def test_a_fault_the_loop_finds_is_logged_at_the_time_since_the_runs_start(harness):
    """The fault log's time is the wall time since the run's start ``t0``, not the
    clock's own reading: a clock that reads 7 s at the start, a device fault at tick
    260 of 1 ms: logged at 0.26 s."""
    h = harness()
    h.core.begin(7_000_000_000)

    def report(d, raw, fresh):
        d.device_fault = "the device says no" if d.sim.tick == 260 else ""
        return fresh

    scripted(h, on_read=report)
    h.step(n=270)
    assert h.run.views.faults[0, 2] == FAULT_DEVICE
    assert h.run.views.faults[0, 0] == pytest.approx(0.260, abs=1e-12)


def test_an_emergency_stop_after_the_last_tick_is_booked_where_the_zero_begins(harness):
    """A stop request that lands after the last tick's safety stage (a Ctrl-C between a
    tick's safety look and the loop's end) is booked by ``finish`` at tick ``k``, the
    first tick the zeroing covers: every recorded row from the fault's tick on carries
    zero duty, and the last tick done (``k - 1``) kept the command it had sent."""
    h = harness()
    h.step(n=300)
    h.run.views.control[C["estop"]] = 1  # after tick 299's safety stage
    h.core.finish(stopped_by_signal=True)
    rows = h.drain()
    tick = int(h.run.views.faults[0, 1])
    assert rows["duty_commanded"][299] != 0.0  # the wall's force, sent before the stop
    assert tick == 300
    assert np.all(rows["duty_commanded"][tick:] == 0.0)

"""Shared helpers for the tests."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import pytest

from hapticlab.device import get_preset


def frictionless(device, **overrides):
    """The device with dry friction and gravity off (plus any overrides)."""
    values = {"coulomb_friction": 0.0, "static_friction": 0.0, "inclination": 0.0, **overrides}
    return device.with_overrides(values)


def ideal_sensors(device):
    """The device with an ideal encoder and unfiltered, noise-free sensors."""
    d = device.with_overrides({"counts_per_rev": 0, "current_filter_cutoff": 0.0})
    if d.force_sensor is not None:
        d = dataclasses.replace(d, force_sensor=dataclasses.replace(
            d.force_sensor, force_filter_cutoff=0.0, force_noise=0.0, force_offset=0.0))
    return d


#: the files whose tests run a loop or a browser against the real clock and need a core
#: to themselves: CI runs them in one process after the rest has run on two workers
#: (.ci/run), since a second worker beside them takes the core their loop needs (a
#: missed-deadline fault, a slider ramp not done in its time), which is timing luck, not
#: what they test. Files whose live runs pass --max-missed 1000000 or only wait on sockets
#: with generous timeouts run on the workers.
#: (tests/test_cli_interrupt.py is not one: its SIGINTs are timed by the command's own
#: progress through a one-page pipe, on a fast machine or a loaded one, its docstring says)
REALTIME_FILES = frozenset({
    "test_attack_host.py", "test_attack_udp.py",
    "test_environment_view.py", "test_live.py",
    "test_live_cli.py", "test_live_hand.py", "test_view_browser.py", "test_view_drive.py",
    "test_view_truth.py",
})
#: the tests of those files that run no loop against the real clock (refusals before a
#: start, pure functions, a loop that never starts ticking): they run on the workers, where
#: the real-clock phase's one process would spend ~40 s on them.
#: So do the tests whose loop runs on ``sim`` (or a driver wrapping it, tests/live_drivers.py)
#: with no fault of timing (``max_missed`` 1e6; two keep the default 20 and assert nothing
#: a missed-deadline fault would change: the timing summary's keys, a start that returns
#: after the first tick) and asserts nothing of the clock: the
#: simulated plant advances one period per tick whatever the wall clock does, a late tick
#: changes no figure (runtime/safety.py, rule 5; the start ramp and a scene's or a gain's
#: ramp count ticks, not seconds), and each waits on a tick with a 60 s bound. A worker's
#: load only makes their runs take longer. Those that bound a wall-clock time (the loop's
#: zeroing within 0.5 s, a hung driver ended after 1 s, the watchdog's age, a jitter under
#: 0.4 s), run over UDP or a serial link, or assert on warnings a late tick can add stay in
#: the real-clock phase, and so do those that send a running loop a request (a scene or
#: gain change, an emergency stop, a cleared fault, a refused change) that must reach it
#: before its short run ends: on a starved core the loop ran out its last 700 ticks before
#: the test's process sent the change (test_a_gain_change_is_ramped_never_stepped, beside
#: the real-clock phase at nice 19). (The timing summary's test asserts its keys and
#: relations that hold at any rate.)
OFF_CLOCK_TESTS = frozenset({
    ("test_live_cli.py", "test_bad_input_gives_one_line_and_status_2"),
    ("test_live_cli.py", "test_an_unreachable_server_gives_one_line_and_status_2"),
    ("test_live_cli.py", "test_an_architecture_needing_a_missing_force_sensor_is_refused"),
    ("test_live_cli.py", "test_a_remote_device_without_the_force_sensor_is_refused"),
    ("test_live.py", "test_pf_exiting_in_the_flags_says_exiting_before_the_zombie"),
    ("test_live.py", "test_a_process_is_seen_exiting_as_a_zombie_and_once_reaped"),
    ("test_live.py", "test_the_api_refuses_calls_out_of_order"),
    ("test_live.py", "test_live_sim_follows_the_offline_engine_exactly"),
    ("test_live.py", "test_force_ramps_up_on_start_as_t_over_ramp_time"),
    ("test_live.py", "test_nan_in_the_force_sensor_faults_and_zeroes"),
    ("test_live.py", "test_a_driver_failure_is_a_logged_fault_and_zero_force"),
    ("test_live.py", "test_a_killed_loop_process_is_reported_as_a_fault"),
    ("test_live.py", "test_a_delayed_law_with_the_start_ramp_runs_live_as_offline"),
    ("test_live.py", "test_a_main_process_gone_during_the_start_leaves_no_traceback"),
    ("test_live.py", "test_the_summary_reports_timing_with_its_keys"),
    ("test_live_cli.py", "test_a_replayed_sim_recording_reproduces_the_run"),
    ("test_live_cli.py", "test_the_status_line_says_when_less_force_was_rendered"),
    ("test_live_hand.py", "test_every_declared_range_is_valid_and_holds_the_architectures_default"),
    ("test_view_drive.py", "test_the_drives_figures_are_the_listings"),
    ("test_view_drive.py", "test_each_limit_is_flagged_at_its_bound_and_not_inside"),
    ("test_environment_view.py", "test_scene_objects_by_hand"),
    ("test_environment_view.py", "test_a_rows_object_state_reaches_the_view"),
})


#: files whose workers' tests (not ``realtime``) CI runs beside the real-clock phase, on
#: every core but the last and at the lowest priority (.ci/run): a live loop takes the last
#: core it may use (runtime/live.py, ``_default_cpu``), and these never run there, so the
#: real-clock tests keep a core to themselves. What runs beside them are those that
#: tolerate a starved core: loops on ``sim`` with no fault of timing (:data:`OFF_CLOCK_TESTS`)
#: and pure functions, each waiting with bounds of 10 s or more (not test_live_cli.py: a
#: device server of its own must answer a HELLO within 1 s). That phase left about 0.8 of
#: the two cores idle (its loops sleep or wait on sockets and browsers), and these tests
#: cost the workers about 30 s of CPU
BESIDE_CLOCK_FILES = frozenset({"test_live.py"})
#: workers' files of computation alone (no process, socket, clock, sleep or cluster:
#: tests/test_ci_lists.py reads each for them) that run beside the real-clock phase too,
#: on the same terms, where its idle core takes them off the workers' two: about 75 s of
#: the workers' time (a warm run's durations, issue 20 tranche 9; the beside job, 45 s of
#: them then, ended 58 s before the real-clock phase)
BESIDE_WORKER_FILES = frozenset({
    "test_margins_grid.py", "test_task_closed_loop_impedance.py", "test_simulated_bound.py",
    "test_signals.py", "test_environment_objects.py", "test_tune.py", "test_plots.py",
    "test_articulated_plant.py", "test_tune_zwidth.py",
})


#: the files whose tests compile in kernel caches of their own (a copy of the package, a
#: private NUMBA_CACHE_DIR) and use nothing of the shared one: CI runs them on the core
#: that is free while the shared cache is filled (.ci/run, tests/warm_kernels.py)
OWN_CACHE_FILES = frozenset({"test_numba_cache.py"})
#: single tests of other files that do the same (file name, test name): the Ctrl-C during
#: a cold compile compiles simulate's kernels into a cache of its own, for seconds; on a
#: core shared with a second pytest worker's processes, the test's reader once got the
#: SIGINT out only after the compile (load ~17). There it has the free core to itself
OWN_CACHE_TESTS = frozenset({("test_cli_interrupt.py", "test_ctrl_c_while_numba_compiles")})


def ci_files(names) -> list[str]:
    """The paths from the repository's root of those of ``names`` that exist (.ci/run
    names the files a phase collects, so that it imports no other test module)."""
    here = Path(__file__).parent
    return sorted(f"tests/{n}" for n in names if (here / n).is_file())


def pytest_configure(config):
    config.addinivalue_line("markers", "own_cache: compiles in kernel caches of its own "
                            "(tests/conftest.py); CI runs these while it fills the shared one")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if (item.path.name in REALTIME_FILES
                and (item.path.name, item.originalname) not in OFF_CLOCK_TESTS):
            item.add_marker(pytest.mark.realtime)
        if (item.path.name in OWN_CACHE_FILES
                or (item.path.name, item.originalname) in OWN_CACHE_TESTS):
            item.add_marker(pytest.mark.own_cache)


@pytest.fixture(scope="session")
def chromium():
    """One headless Chromium for every browser test of a run (tests/view_support.py):
    Playwright's start, the browser's launch and its close cost about 2.5 s each time, four
    times in the real-clock phase. Each test opens pages of its own (``new_page`` makes a
    fresh context: no cookie, storage or cache is shared), so only the browser's process
    is common to them."""
    sync_api = pytest.importorskip("playwright.sync_api")
    from view_support import launch_chromium

    with sync_api.sync_playwright() as p:
        browser = launch_chromium(p)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture
def kth():
    return get_preset("kth-ballscrew")


def run_tune(argv, capsys):
    """``hapticlab tune ARGV`` through its own parser: (exit status, stdout)."""
    from hapticlab.cli import tune as cli

    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers())
    args = parser.parse_args(["tune", *argv])
    code = args.func(args)
    return code, capsys.readouterr().out

"""Simulation clock: exact fixed steps, step length bounds, pacing and slips."""

import pytest

from sitl.clock import CATCH_UP, MAX_WALL_STEP_RATE, Pacer, SimClock, physics_step


def test_sim_clock_is_exact_after_many_steps():
    clock = SimClock(0.02)
    for _ in range(250_000):
        clock.tick()
    assert clock.now == pytest.approx(5000.0, abs=1e-9)
    assert clock.time_boot_ms == 5_000_000
    assert clock.time_usec == 5_000_000_000


def test_physics_step_grows_only_when_free_running():
    assert physics_step(50, 1, lockstep=False) == pytest.approx(0.02)
    assert physics_step(50, 100, lockstep=False) == pytest.approx(100 / MAX_WALL_STEP_RATE)
    assert physics_step(50, 100, lockstep=True) == pytest.approx(0.02)
    with pytest.raises(ValueError):
        physics_step(0, 1, False)


class _Wall:
    """A wall clock the test moves by hand (no sleeps, nothing for the scheduler to decide)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_pacer_maps_sim_time_to_wall_time_and_slips_when_late():
    wall = _Wall()
    pacer = Pacer(speedup=10, clock=wall)
    pacer.anchor(5.0)
    assert pacer.deadline(6.0) == pytest.approx(100.1)
    wall.t += 0.15  # 1.5 s of simulation late at 10x: within MAX_LAG, no slip
    pacer.check_lag(5.0)
    assert pacer.slips == 0
    wall.t += 0.2  # 3.5 s late
    pacer.check_lag(5.0)
    assert pacer.slips == 1 and pacer.deadline(5.0) == pytest.approx(wall.t)
    lock = Pacer(speedup=10, lockstep=True, clock=wall)
    lock.anchor(0.0)
    wall.t += 0.3
    lock.check_lag(0.0)
    assert lock.slips == 0
    with pytest.raises(ValueError):
        Pacer(0)


def test_a_late_loop_catches_up_at_a_bounded_rate():
    wall = _Wall()
    pacer = Pacer(speedup=10, clock=wall)
    pacer.anchor(0.0)
    wall.t += 0.1  # 1 s of simulation behind
    pacer.step_started()
    # the next 0.1 s step is overdue, but may run only 0.1 / (CATCH_UP * 10) s after the last
    assert pacer.next_step(0.1, 0.1) == pytest.approx(wall.t + 0.01 / CATCH_UP)

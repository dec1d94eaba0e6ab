"""The vehicle's battery: energy drawn from speed through the water, voltage, charge state.

Power drawn (W) is ``SIM_BAT_IDLE`` (electronics, always) plus, when armed,
``SIM_BAT_DRAG * s**3`` for an own speed ``s`` (m/s) through the water (drag power grows with
the cube of the speed), plus ``SIM_BAT_HOVER`` while a copter is airborne. The pack holds
``SIM_BAT_CAP`` Wh and starts at ``SIM_BAT_START`` of it. It is a 4-cell lithium pack whose
open-circuit voltage falls linearly from 4.2 V a cell (full) to 3.5 V (empty); the current
is power over voltage. Time remaining is the energy left over the power averaged over the
last :data:`AVERAGE_SECONDS` (simulation time). When empty nothing but the electronics runs:
the vehicle drifts (:class:`sitl.vehicle.Vehicle` gives no thrust).

Charge states (BATTERY_STATUS ``charge_state``): OK, LOW at or below ``SIM_BAT_LOW``,
CRITICAL at or below half of it, EMERGENCY when empty.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

CELLS = 4
CELL_FULL = 4.2  #: volts a cell, full
CELL_EMPTY = 3.5  #: volts a cell, empty
#: Seconds (simulation) of the power average behind the time remaining.
AVERAGE_SECONDS = 10.0


@dataclass(frozen=True)
class BatteryReading:
    """What telemetry reports: ``remaining`` fraction, ``voltage`` V, ``current`` A,
    ``consumed_wh`` and ``consumed_mah`` since boot, ``time_remaining`` s (None while the
    average power is zero), ``charge_state`` a MAV_BATTERY_CHARGE_STATE."""

    remaining: float
    voltage: float
    current: float
    power: float
    consumed_wh: float
    consumed_mah: float
    time_remaining: float | None
    charge_state: int


class Battery:
    """Energy bookkeeping of one pack (see the module docstring).

    ``capacity_wh`` and ``start`` (fraction) set the pack; :meth:`step` draws from it.
    """

    def __init__(self, capacity_wh: float, start: float = 1.0):
        self.capacity_wh = float(capacity_wh)
        self.energy_wh = self.capacity_wh * min(max(float(start), 0.0), 1.0)
        self.consumed_wh = 0.0
        self.consumed_mah = 0.0
        self.power = 0.0
        self._average: float | None = None

    @property
    def remaining(self) -> float:
        """Fraction of the capacity left, in [0, 1]."""
        if self.capacity_wh <= 0:
            return 0.0
        return min(max(self.energy_wh / self.capacity_wh, 0.0), 1.0)

    @property
    def empty(self) -> bool:
        return self.energy_wh <= 0.0

    @property
    def voltage(self) -> float:
        return CELLS * (CELL_EMPTY + (CELL_FULL - CELL_EMPTY) * self.remaining)

    @staticmethod
    def draw(idle: float, drag: float, hover: float, own_speed: float, armed: bool, airborne: bool):
        """Power in W for the given state (see the module docstring)."""
        power = idle
        if armed:
            power += drag * own_speed**3 + (hover if airborne else 0.0)
        return power

    def step(self, dt: float, power: float) -> None:
        """Draw ``power`` W for ``dt`` seconds (no more than is left, bar the electronics)."""
        self.power = power
        energy = power * dt / 3600.0
        self.energy_wh = max(self.energy_wh - energy, 0.0)
        self.consumed_wh += energy
        self.consumed_mah += 1000.0 * energy / self.voltage
        if self._average is None:
            self._average = power
        else:
            self._average += min(dt / AVERAGE_SECONDS, 1.0) * (power - self._average)

    def reading(self, low: float) -> BatteryReading:
        """The pack's state, with the LOW threshold ``low`` (fraction)."""
        remaining, voltage = self.remaining, self.voltage
        if self.empty:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
        elif remaining <= low / 2:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
        elif remaining <= low:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
        else:
            state = mavlink.MAV_BATTERY_CHARGE_STATE_OK
        left = None
        if self._average is not None and self._average > 1e-9:
            left = self.energy_wh * 3600.0 / self._average
        return BatteryReading(
            remaining=remaining,
            voltage=voltage,
            current=self.power / voltage,
            power=self.power,
            consumed_wh=self.consumed_wh,
            consumed_mah=self.consumed_mah,
            time_remaining=left,
            charge_state=state,
        )

"""The ``canopen`` package's services on tiltcan's bus and clock.

``canopen.Network`` is meant to be subclassed for a custom backend (its docs say
so): frames the node sends are queued with the current time, periodic ones (the
heartbeat) are kept as tasks the profile fires when due, so ``process`` and ``run``
send the same frames at the same times and nothing runs in a thread.
"""

from __future__ import annotations

import math

import canopen

from tiltcan.profiles.view import next_on_grid


class ClockTask:
    """What ``Network.send_periodic`` returns: fired by :meth:`ClockNetwork.due`."""

    def __init__(self, network: "ClockNetwork", can_id: int, data: bytes, period: float) -> None:
        self.network, self.can_id, self.data, self.period = network, can_id, bytes(data), period
        self.next_t = next_on_grid(network.anchor, period, network.now)  # one period after boot-up, on the grid

    def stop(self) -> None:
        if self in self.network.tasks:
            self.network.tasks.remove(self)

    def update(self, data: bytes) -> None:
        self.data = bytes(data)


class ClockNetwork(canopen.Network):
    def __init__(self) -> None:
        super().__init__(bus=None)
        self.now = 0.0
        self.anchor = 0.0  # the boot tick: periodic frames on the output schedule's grid
        self.outbox: list[tuple[float, int, bytes]] = []
        self.tasks: list[ClockTask] = []

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self.outbox.append((self.now, can_id, bytes(data)))

    def send_periodic(self, can_id: int, data: bytes, period: float, remote: bool = False) -> ClockTask:
        task = ClockTask(self, can_id, data, period)
        self.tasks.append(task)
        return task

    def due(self, t: float) -> None:
        """Queue every periodic frame due at or before ``t`` (one per task: a late tick does not burst)."""
        for task in list(self.tasks):
            if t >= task.next_t - 1e-6:
                self.outbox.append((t, task.can_id, task.data))
                task.next_t = next_on_grid(self.anchor, task.period, t)

    def next_due(self) -> float:
        return min((task.next_t for task in self.tasks), default=math.inf)

    def take(self) -> list[tuple[float, int, bytes]]:
        out, self.outbox = self.outbox, []
        return out

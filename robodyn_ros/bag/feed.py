"""
Feeding a recording's commands to the engine in receive order (a step of ``bag.replay``).

``Feed`` offers each recorded command to the core's ``TickEngine`` the way the node's intake
does: a raw twist through ``offer_twist`` (the engine limits and maps it at each tick), an
Ackermann command through ``offer_ackermann``, an applied input or mapped wheel speeds
through ``offer_input``. A change of the recorded reset epoch is the node's ``~/reset`` or an
``initialpose`` teleport just before that tick's step, followed as ``reset`` / ``teleport``.
No rule lives here: what is accepted, held or timed out is the engine's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from robodyn_ros.bag.recording import AT_TICK, Recording
from robodyn_ros.core import TickEngine
from robodyn_ros.core.engine import NEVER  # ``Feed.next_ns`` once every command was offered


class Feed:
    """Hands the recorded commands to the engine in receive order, following resets."""

    def __init__(self, rec: Recording, engine: TickEngine, dt: float) -> None:
        """Prepare the recorded commands of ``rec`` for ``engine`` ticking every ``dt`` [s]."""
        self.rec = rec
        self.engine = engine
        self.dt = dt
        # Raw twists are limited and mapped by the engine at each tick; applied inputs and wheel
        # speeds (mapped on arrival by load_recording) are model inputs, held as they are.
        # ``offer(row, now_ns, stamp_ns)``, a row being the recorded command's two values.
        if rec.command_kind in ('twist', 'odometry'):
            self.offer = _pair_offer(engine.offer_twist)
        elif rec.command_kind == 'ackermann':
            self.offer = _pair_offer(engine.offer_ackermann)
        else:
            self.offer = engine.offer_input
        self.cmd_ns = rec.command_ns.tolist()
        self._receive = self.cmd_ns + [NEVER]  # a sentinel after the last: no bound check
        self.stamps = [0 if stamp == AT_TICK else stamp for stamp in rec.accept_ns.tolist()]
        self.cmd = [tuple(row) for row in rec.command.tolist()]
        self.epochs = rec.epoch.tolist() if rec.epoch is not None else [0.0] * len(self.cmd_ns)
        self.epoch = self.epochs[0] if self.epochs else 0.0
        self.j = 0
        self.resets = 0
        self.next_ns = self.cmd_ns[0] if self.cmd_ns else NEVER  # receive time of the next

    def _advance(self, j: int) -> None:
        self.j = j
        self.next_ns = self.cmd_ns[j] if j < len(self.cmd_ns) else NEVER

    def before_start(self, t_first: int) -> None:
        """Offer the commands received up to the first recorded tick (already in the hold)."""
        cmd_ns, j = self.cmd_ns, self.j
        while j < len(cmd_ns) and cmd_ns[j] <= t_first:
            self.offer(self.cmd[j], t_first, self.stamps[j])
            self.epoch = self.epochs[j]
            j += 1
        self._advance(j)

    def until(self, t_ns: int) -> int:
        """
        Offer every command received up to ``t_ns``, as the node's tick at ``t_ns`` takes.

        :returns: the receive time of the next command (``next_ns``), ``NEVER`` if none is left.
        """
        receive, j, epochs, epoch = self._receive, self.j, self.epochs, self.epoch
        while receive[j] <= t_ns:
            if epochs[j] != epoch:  # the node was reset just before this tick's step
                self.epoch = epoch = epochs[j]
                pose = reset_pose(self.rec, t_ns, self.dt)
                if pose is None:
                    self.engine.reset()
                else:
                    self.engine.teleport(*pose)
                self.resets += 1
            self.offer(self.cmd[j], t_ns, self.stamps[j])  # refused when stale at this tick
            j += 1
        self.j = j
        self.next_ns = next_ns = receive[j]
        return next_ns


def reset_pose(rec: Recording, t_ns: int, dt: float) -> list[float] | None:
    """
    Return the pose (x, y, yaw) the node was teleported to just before the tick at ``t_ns``.

    An ``initialpose`` received within two ticks before it (receive times jitter against the
    tick) is a teleport to that pose at rest; None: it was ``~/reset`` (the initial pose).
    """
    if rec.initialpose_ns is not None and rec.initialpose is not None:
        window = int(2 * dt * 1e9)
        index = int(np.searchsorted(rec.initialpose_ns, t_ns + window // 4, side='right')) - 1
        if index >= 0 and rec.initialpose_ns[index] > t_ns - window:
            return rec.initialpose[index].tolist()
    return None


def _pair_offer(offer: Callable[..., Any]) -> Callable[[tuple[float, float], int, int], Any]:
    """Return ``offer(row, now_ns, stamp_ns)`` calling a two-value offer of the engine."""
    def offer_row(row: tuple[float, float], now_ns: int, stamp_ns: int) -> Any:
        return offer(row[0], row[1], now_ns, stamp_ns)
    return offer_row

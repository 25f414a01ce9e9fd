"""Real time for the bridge's threads: SCHED_FIFO where permitted (like ros2_control's update thread).

The ``daq_bridge`` node gives its sample loop thread ``realtime_priority`` (parameter, default 50)
and the thread that runs its executor one step below: the loop needs the GIL that thread may hold,
and a holder preempted by another process held the loop up (20 ms stalls at 250 Hz before).
Without the privilege the threads run at normal priority (a warning). This module never imports
rclpy.
"""

from __future__ import annotations

import os
import threading


def sched_fifo(priority: int, below: int = 0, what: str = "sample loop") -> tuple[bool, str]:
    """SCHED_FIFO at ``priority - below`` for the calling thread; (done, what to log: "" for nothing).

    Priority 0 (or below 1 after ``below``) or a system without ``sched_setscheduler``: nothing.
    Refused without the privilege: (False, a warning); the thread runs at normal priority.
    """
    prio = priority - below
    if priority <= 0 or prio <= 0 or not hasattr(os, "sched_setscheduler"):
        return False, ""
    try:
        os.sched_setscheduler(threading.get_native_id(), os.SCHED_FIFO, os.sched_param(prio))
    except (PermissionError, OSError) as exc:
        return False, f"{what}: SCHED_FIFO {prio} not permitted ({exc}); running at normal priority"
    return True, f"{what}: SCHED_FIFO priority {prio}"

"""Numbers the whole package shares, each given once: the arm's size and the control defaults.

Nothing here imports anything, so every layer may use it.
"""

from __future__ import annotations

#: The Franka Panda's arm joints (the two fingers are driven by one gripper command):
#: an action is these joints' velocities, then the gripper command.
N_ARM_JOINTS = 7

#: The control loop's default rate (``control.rate_hz``): a tick every 20 ms.
CONTROL_RATE_HZ = 50.0
#: PyBullet steps per control tick by default (``control.physics_substeps``).
PHYSICS_SUBSTEPS = 5
#: Δt at the default rate (s).
CONTROL_DT_S = 1.0 / CONTROL_RATE_HZ

"""Numbers the whole package shares, each given once: the arm's size and the control defaults.

Nothing here imports anything, so every layer may use it.
"""

from __future__ import annotations

#: The Franka Panda's arm joints (the two fingers are driven by one gripper command):
#: an action is these joints' velocities, then the gripper command.
N_ARM_JOINTS = 7

#: The control loop's default rate (``control.rate_hz``): a tick every 20 ms.
CONTROL_RATE_HZ = 50.0
#: PyBullet steps per control tick by default (``physics.substeps``).
PHYSICS_SUBSTEPS = 5
#: Bullet's constraint-solver iterations per step by default (``physics.solver_iterations``).
SOLVER_ITERATIONS = 50
#: Bullet's contact error reduction by default (``physics.contact_erp``): PyBullet's own
#: value, measured as the one that leaves every trajectory unchanged.
CONTACT_ERP = 0.08
#: Δt at the default rate (s).
CONTROL_DT_S = 1.0 / CONTROL_RATE_HZ

# A held world at rest (``control.quiescence``, design.md §4.9): speeds below these count
# as still. Measured on paper_oracle's blocking holds (docs/performance.md): the arm's
# velocity motors let it creep against gravity at 3e-4 to 3.1e-3 rad/s, carrying a
# grasped object at about 1e-3 m/s; held fingers move at 1e-6 to 3e-5 m/s; resting
# objects settle below 1e-9 m/s, the groceries' cans jitter at about 1e-3 rad/s.
#: Arm joint speed (rad/s).
REST_JOINT_VEL_RAD_S = 0.005
#: Finger speed (m/s).
REST_FINGER_VEL_M_S = 0.001
#: Linear speed of a task object (m/s).
REST_LINEAR_M_S = 0.002
#: Angular speed of a task object (rad/s).
REST_ANGULAR_RAD_S = 0.02

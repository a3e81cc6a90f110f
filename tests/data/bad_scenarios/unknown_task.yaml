# The task must be one of spo_des.robot.TASKS.
task: pick_cherries

"""Small recipe and trace texts shared by the recipe, CLI-error and posterior tests
(imported as `recipes`: conftest.py puts tests/ on the path)."""

# a one-parameter lift fit to a 3-point angle trace written beside it as trace.csv
LIFT_RECIPE = """
title = "test"
[free.M_max]
init = 1.9
lower = 1.6
upper = 5.0
[[experiment]]
name = "e"
model = "lift"
t_end = 2.0
[[measurement]]
type = "trace"
file = "trace.csv"
columns = ["phi"]
"""

GOOD_TRACE = "t [s],phi [rad],sigma_phi [rad]\n0.0,0.0,0.01\n0.5,0.3,0.01\n1.0,1.2,0.01\n"

# a lift sweep of 4 designs in 4 chunks of 1 (memory_mb = 0.002)
SMALL_SWEEP = """
[sweep]
model = "lift"
t_end = 0.5
dt = 1e-2
memory_mb = 0.002
[vary.M_max]
values = [1.8, 2.0, 2.2, 2.4]
"""

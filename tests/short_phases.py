"""A planar programme with phases too short for the signals' smoothing (shared by the
tests of the short-phase notes: tests/test_programme.py, test_fit_report.py and
test_sweep.py; conftest.py puts tests/ on the path).

Phase 1 ('flick', 0.03 s) and phase 3 ('late', 0.03 s, starting at 0.53 s) are shorter
than 5.9 w = 0.118 s at the default w = 20 ms; phase 2 (0.5 s) is not.
"""

PROGRAMME = """
n_segments = 2
[[block]]
  [[block.phase]]
  name = "flick"
  duration = 0.03
  expanders = [1]
  [[block.phase]]
  duration = 0.5
  magnets = [1, 2]
  [[block.phase]]
  name = "late"
  duration = 0.03
"""

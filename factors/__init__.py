"""Factor constructors for gipgraph's graphs, one module per factor family.

Everything here depends on gtsam and numpy only, and builds GTSAM's own C++ factors (no Python
CustomFactor: those hold the GIL and are called once per factor per linearisation).
"""

"""The names of the attitude estimators the virtual EM can fly (rig/em/estimators.py), apart from the estimators
themselves: `hil em --estimator` offers them at argument parsing, before the node is on the bus, and must not
pay for numpy there (its first heartbeat waits on it)."""

ESTIMATORS = ("ukf", "dmr", "mekf")   # ukf: the thesis's own filter in the FSW (rig/em/attitude_kf.py)

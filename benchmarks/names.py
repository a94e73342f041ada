"""The names ``honu-bench`` accepts, in a module that imports nothing (``--help`` stays fast)."""

SUITES = (
    "quick",
    "thesis",
    "units",
    "consistent",
    "selection",
    "speed",
    "peers",
    "data",
    "rl",
    "robot",
)
BACKENDS = ("serial", "joblib", "dask")

"""socplan's pure computation layer: battery, drone, car, ΔSOC table, scheduling, missions.

Nothing in this package opens a socket, talks MAVLink or serves HTTP; files are read and
written only through explicit ``load_*``/``save_*`` functions. SI units throughout; SOC is a
fraction 0–1.
"""

__all__ = ["__version__"]
__version__ = "0.1.0"

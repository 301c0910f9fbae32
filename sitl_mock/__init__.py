"""A simulated MAVLink multicopter (ArduPilot or PX4 personality) with a physics battery."""

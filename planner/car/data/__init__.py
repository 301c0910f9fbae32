"""Shipped SYNTHETIC benchmark routes (CSV) and their generator record; see docs/car.md."""

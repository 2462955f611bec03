"""Synthetic UAV flights: procedural / CMP facades, flight plans, pinhole rendering."""

"""Scenario files shipped with nsb-mujoco (installed as package data)."""

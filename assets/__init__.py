"""MJCF fragments of nsb-mujoco (installed as package data)."""

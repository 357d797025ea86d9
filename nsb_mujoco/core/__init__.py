"""The math, written once: compiled row functions on one batch row (no MuJoCo, no Gymnasium).

``outer`` the NSB layer, ``controllers`` the inner laws, ``metrics`` the per-step errors and the metric
sums, ``tasks`` the reinforcement-learning tasks (reward, episode end, observation); ``jit``, ``records`` and ``linalg`` what they share.
"""

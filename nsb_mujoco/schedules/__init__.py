"""Time → inputs: the target's and obstacles' motion, disturbances and measurement noise, faults.

Schedules are data evaluated at times (any shape of times, one per batch row and step); nothing
here knows the plant or the controllers.
"""

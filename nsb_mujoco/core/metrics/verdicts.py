"""The verdict of a run (:data:`~.registry.VERDICT_KEYS`): whether it did its task, and the first criterion it
missed, in words."""

from __future__ import annotations


def disabled_text(disabled) -> str:
    """``disabled_robots`` (metric_values') as words: 'robot 2 disabled from t = 0 s; robot 4 disabled from
    t = 30 s' ('' for none)."""
    return "; ".join(f"robot {d['robot']} disabled" + ("" if d.get("start_time") is None
                                                        else f" from t = {d['start_time']:g} s") for d in disabled)


def verdict(metrics, worst, params, dt: float, diverged: bool) -> dict:
    """``success`` and ``failure`` (the first criterion missed, its value, tolerance and robot; None on success)
    of a run's metrics; worst: each final-window mean's (value, robot), "reference": (steps, robot, speed): the
    robot whose reference was fastest at the first step capped and that speed before the cap, "collision": (step, (i, j), closest
    approach) of the first two robots whose bodies overlapped, "contact": (step, (robot, obstacle), closest
    approach) of the first robot whose body overlapped an obstacle's."""
    def failed(reason):
        return {"success": False, "failure": reason}

    if diverged:
        return failed("the run diverged")
    if "all disabled" in worst:
        return failed("every robot was disabled in the final window ("
                      + (disabled_text(worst["all disabled"]) or "lost or with a dead actuator") + ")")
    if "tracking" not in worst:
        return failed("no step in the final window")
    if "reference" in worst:
        steps, robot, speed = worst["reference"]
        return failed(f"robot {robot}'s reference speed {speed:.3g} m/s capped at {params['reference_speed_cap']:.3g}"
                      f" m/s (outer.max_reference_speed) on {steps} control step(s)")
    for key, name, tolerance, where in (
            ("tracking", "tracking error", params["tracking_tolerance"], "robot"),
            ("radius", "radius error", params["radius_tolerance"], "robot"),
            ("spacing", "spacing error", params["spacing_tolerance"], "ring edge ending at robot")):
        value, robot = worst[key]
        if not value <= tolerance:
            return failed(f"{name} {value:.3g} m > {tolerance:.3g} m ({where} {robot})")
    clearance = metrics["obstacle_clearance_min"]
    if clearance is not None and not clearance >= params["minimum_clearance"]:
        return failed(f"obstacle clearance {clearance:.3g} m < {params['minimum_clearance']:.3g} m "
                      "(d − clearance margin)")
    if params["forbid_collisions"]:  # the earlier of a robot's body in an obstacle's and two robots' bodies
        hits = []
        if "contact" in worst:
            step, (robot, obstacle), gap = worst["contact"]
            hits.append((step, f"robot {robot} hits obstacle {obstacle} from t = {step * dt:.1f} s: their centres "
                               f"come {gap:.3g} m apart < the sum of their radii (success.collisions: forbid)"))
        if "collision" in worst:
            step, (i, j), gap = worst["collision"]
            hits.append((step, f"robots {i} and {j} collide from t = {step * dt:.1f} s: their centres come {gap:.3g} "
                               f"m apart < {params['collision_distance']:.3g} m (success.collisions: forbid)"))
        if hits:
            return failed(min(hits)[1])
    separation = metrics["robot_separation_min"]
    if params["minimum_separation"] > 0 and separation is not None and not separation >= params["minimum_separation"]:
        return failed(f"robot separation {separation:.3g} m < {params['minimum_separation']:.3g} m "
                      "(robot avoidance distance − separation margin)")
    if params["final_separation"] > 0 and "separation" in worst:
        value, (i, j) = worst["separation"]
        if not value >= params["final_separation"]:
            return failed(f"robots {i} and {j} {value:.3g} m apart in the final window < "
                          f"{params['final_separation']:.3g} m (success.final_separation)")
    return {"success": True, "failure": None}

"""sim/sitl: flying ``tland onboard`` against real autopilots in software-in-the-loop.

    paths       where the SITL builds are (``../shared/sitl`` beside the repo, or $TLAND_SITL_DIR)
    arducopter  ArduCopter SITL as a process: parameters, home, speed-up
    bridge      the autopilot's ground truth -> the thermal renderer -> camera frames on Zenoh;
                truth log, STATUSTEXT capture, a link that can be cut
    flight      one whole flight (pad, autopilot, bridge, ``tland onboard``) in a private network
                namespace, with scripted events, ending in one JSON report

The real autopilot runs its own physics, estimator and controllers; only the camera is
simulated here (the autopilots have none), rendered from the simulator's true pose.
"""

"""The benchmarks behind ``tland bench NAME``: each module's ``main(argv)`` prints a readable
table and, with ``--json``, one JSON object as the only thing on stdout (the table then goes to
stderr).

    firmware     pad firmware on its plant model (padfw-bench, padfw-sim, the fuzz target)
    pad          the pad service against padfw-sim (time to READY, Zenoh latencies)
    perception   detector + estimator per frame on rendered thermal images, replay RSS
    registry     the registry under N simulated pads
    latency      the onboard real-time path, frame to setpoint
"""

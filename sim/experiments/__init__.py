"""The paper's experiments (section 5) behind ``tland experiment NAME``: open-loop perception
(:mod:`sim.experiments.perception`), the closed-loop flights and the Monte Carlo / fault campaigns.

Each closed-loop ``*_main(argv)`` is a ``tland experiment NAME`` entry: it flies the lockstep closed loop
(:mod:`sim.closedloop`) through the real path (thermal renderer -> detector -> estimator -> EKF ->
guidance -> vehicle), prints a table (beside the paper's figures where the paper has them),
writes PNG plots and ``metrics.json`` into ``--out DIR``, and with ``--json`` prints one JSON
object as the only thing on stdout (the table then goes to stderr). All accept ``--camera FILE`` (CameraModel JSON) and ``--pad FILE``
(PadInfo JSON), ``--seed`` and ``--geometric`` (truth + noise instead of rendering: fast, for
tests and cross-checks).

Noise model (every run; see sim.vehicle.sensors and sim.vehicle.multicopter): IMU 100 Hz with
accelerometer noise 0.03 m/s^2 and bias std 0.05 m/s^2 per axis, gyro noise 0.002 rad/s and bias
0.002 rad/s; autopilot roll/pitch offset up to 0.3 deg (random direction) plus 0.1 deg noise; radar
20 Hz, 2 cm + 1 %, 2 % dropouts; camera 10 Hz, 80 ms exposure-to-EKF latency; renderer NETD 50 mK
with fixed-pattern noise (sim.render); autopilot velocity estimate noise 1 cm/s plus a random-walk
bias up to 5 cm/s; wind mean + Gauss-Markov gusts with a 1/7 power-law profile (at 10 m).

    perception.py       tland experiment perception        open loop, per scenario, beside the paper
    accuracy.py         tland experiment step-takeoff      Fig. 10a: 1 m steps every 3 s to 9 m, PnP vs IMU vs EKF
                        tland experiment circle            Fig. 10b: circle at 8 m with yaw through 360 deg
                        tland experiment hover-mocap       Table 2: 30 s hover at 0.5-2 m
    takeoff_landing.py  tland experiment takeoff-landing   pad -> 15 m -> pad
    monte_carlo.py      tland experiment landing-mc        Monte Carlo landings from 15 m (--runs N --seed S --jobs 2)
    faults.py           tland experiment faults            not-ready pad, 3 s dropout, 20 % outliers, radar dropouts,
                                                           frozen camera

What they share (command line, models, error statistics, plots, output) is :mod:`sim.experiments.common`.
"""

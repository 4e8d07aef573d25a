"""The paper's controller in your own loop: construct once, call at the control rate.

    python examples/user_loop.py

A 500 Hz control loop around a simple plant integrator (your flight code or simulator goes
there): the controller returns the torque [N·m, body frame] to hold for one period.
"""

import numpy as np

import so3control as s3
from so3control.geometry import so3

J = np.diag([0.1, 0.1, 0.15])  # kg·m²
T = 1.0 / 500.0  # control period [s]
R_d = so3.R_from_euler_zyx(np.radians([30.0, 10.0, -20.0]))  # desired attitude (yaw, pitch, roll)

ctrl = s3.ContinuousSMC(J, preset="levant")  # construct once
R, Omega = np.eye(3), np.zeros(3)  # the vehicle: R body→inertial, Omega body rate [rad/s]
ctrl.reset(t=0.0, R=R, Omega=Omega, R_d=R_d)
body = s3.RigidBody(J)
d = s3.Sinusoid(0.05, 0.5, onset=2.0)  # an unknown disturbance the controller must reject

for k in range(int(round(3.5 / T))):
    t = k * T
    tau = ctrl.update(t, R, Omega, T, R_d=R_d)  # call at the control rate
    for _ in range(10):  # your plant: here 10 Euler substeps of the rigid body (1)
        h = T / 10
        Omega = Omega + h * body.dOmega(Omega, tau, d(t))
        R = R @ so3.exp(h * Omega)

angle = np.degrees(so3.rotation_angle(R_d.T @ R))
print(f"after 3.5 s: attitude error {angle:.4f} deg")
print(f"disturbance estimate {np.round(ctrl.dhat, 4)} N·m, true {np.round(d(t), 4)} N·m")

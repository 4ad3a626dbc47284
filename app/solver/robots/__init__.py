"""The arms: planar chains, URDF and library robots as CasADi functions, their actuators and the
spatial inverse kinematics."""

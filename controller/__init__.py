"""Spool-position controller: reference profiles, Kalman velocity estimator, control laws, actuator map."""

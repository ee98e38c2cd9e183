"""Hokuyo laser driver (SCIP 2.0 over serial or TCP) publishing the same ``scan`` as sensor_sim."""

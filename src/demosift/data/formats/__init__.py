"""Dataset formats: robomimic-style HDF5 (native), LeRobot v2.1/v3 directories, NPZ."""

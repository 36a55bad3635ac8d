"""`rigd calibrate`: a guided two-point calibration of each level sensor and each pump output
against the driver. fit.py: the pure fitting and the TOML tables; session.py: talking to the
driver and the operator; write.py: the tables into the config file, its comments kept."""

"""What a run leaves: the result and its CSV, NPZ and MCAP files, plots, and sweeps of many
runs.
"""

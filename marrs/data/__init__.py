"""Motion data: the ReGenNet HDF5 layout, labels, windows, model features, statistics.
numpy + h5py only."""

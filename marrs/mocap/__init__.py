"""Motion capture onto SMPL-X (numpy only, so a capture process imports it without torch):
BVH files (any of the common joint namings, rest poses, units and axes), AMASS SMPL-X
files, VMC bone streams, and camera landmarks."""

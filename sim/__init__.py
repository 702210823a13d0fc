"""MuJoCo: the scene, physics under position control, offscreen rendering, simulation
metrics, and the virtual Dynamixel servo chain. Reads robot descriptions from retarget;
no torch."""

"""The digital twin: a simulated robot, camera and bulbs that know the ground truth."""

"""The simulated coupled-tank rig: plant physics (plant.py), its config and the sim driver."""

"""Fingertip motion planning on a Drake plant: IK and joint trajectories (no LeafSystems)."""

"""Closed-loop trials of VOA-Grasp (``voa trial``): simulated episodes per assistance policy,
through the actor's, the helper's and the simulator's own code paths, without DDS."""

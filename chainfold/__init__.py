"""chainfold: fold a serial chain into a rigid lattice."""

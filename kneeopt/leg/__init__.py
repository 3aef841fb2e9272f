"""The multibody leg: URDF model, knee coupling, motions, loads and inverse dynamics."""

"""The paper's parametric Lagrangian model of the roller battery (no sensors, no files)."""

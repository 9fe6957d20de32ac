"""The simulation step before it was made faster: the reference of the equality tests."""

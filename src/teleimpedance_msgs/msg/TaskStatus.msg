# Peg-in-hole task status, published by the simulation.
Header header
string phase              # scenario phase: reach, carry, align, insert, done (or "" if unknown)
float64 insertion_depth   # depth of the peg's bottom face below the hole's rim [m]; <= 0 outside
float64 lateral_error     # horizontal distance between peg and hole axes [m]
bool peg_grasped          # the peg is between the closed fingers
bool success              # insertion_depth >= the configured success depth

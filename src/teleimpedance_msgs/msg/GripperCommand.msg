# Gripper command (Franka Hand: two parallel fingers).
Header header
bool closed       # true: grasp (close with the given force), false: open to width
float64 width     # opening target when open: distance between the fingers [m, 0..0.08]
float64 force     # grasp force when closed [N, 0..70]

"""pybullet simulation of the Panda and the peg-in-hole scene (ROS-free).

``scene`` builds the scene into any pybullet client (physics or a render mirror), ``controller``
holds the Cartesian impedance law, ``robot`` the stepping simulation (``SimRobot``).
"""

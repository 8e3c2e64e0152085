"""The second planner: depth sensors riding on a mobile manipulator (Stähr et al. 2014). ``cell``
reads a cell file's ``[mobile]`` table; ``robot`` the platform and arm and their states along the
path; ``human`` the person as cylinders walking their path; ``danger`` the kinetostatic danger field
(eqs. 18–19); ``mounts`` the sensor mounts on the robot's links; ``human_visibility`` the free area
and human visibility per configuration (eqs. 10–17); ``search`` the sensor-set search with the cost
J (eq. 20); ``pipeline`` chains them into a plan; ``cli`` is its command line."""

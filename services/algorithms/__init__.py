"""Pure numerics of the thesis: autopilot (ch. 4), collision avoidance (ch. 5), formation guidance
(ch. 6), obstacle kinematics (3.20). No I/O, no messages, no Zenoh: the service cores wrap them."""

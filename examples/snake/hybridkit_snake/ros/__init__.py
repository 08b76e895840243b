"""The snake as a ROS 2 node, and its body emulated behind the same topics (extra
``hybridkit-snake[ros]``): ``hybridkit-snake ros`` and ``hybridkit-snake ros-emulate``."""

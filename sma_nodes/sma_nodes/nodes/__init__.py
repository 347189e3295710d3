"""The rig's ROS 2 nodes: thin adapters between topics, parameters and the core."""

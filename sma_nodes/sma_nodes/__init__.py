"""ROS 2 nodes and numerical core of the SMA structural damage identification test rig."""

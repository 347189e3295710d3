"""Driving the node graph: a client of the rig, the node process launcher, the graph campaign
driver, and the recording of the shipped sample bags."""

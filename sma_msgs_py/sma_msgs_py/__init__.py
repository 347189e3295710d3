"""Pure-Python message helpers and conversions for the SMA test rig."""

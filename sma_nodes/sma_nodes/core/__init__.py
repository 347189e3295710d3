"""Numerical core of the SMA damage-identification rig.

Plain functions and small dataclasses on numpy arrays. Nothing in this
package imports rclpy, so every piece can be tested against analytic truth
and used offline on recorded data.
"""

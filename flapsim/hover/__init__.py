"""Closed-loop hover of a two-winged flapping MAV: wingbeat commands, trim, controllers, scenarios."""

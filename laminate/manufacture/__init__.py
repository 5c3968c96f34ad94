"""Manufacture: from a design to what the laser cuts."""

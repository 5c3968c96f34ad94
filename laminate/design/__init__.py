"""Designs: values, parsing and validation."""

"""Residential area (placeholder until built)."""

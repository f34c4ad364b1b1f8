"""Graspable objects: specs, procedural sets and their randomisation."""

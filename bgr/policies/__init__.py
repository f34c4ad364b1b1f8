"""Shipped trained policies, one folder per robot name (`bgr eval --policy teacher|student`).

Each folder holds teacher.pt and student.pt (safe checkpoints, see bgr.learn.checkpoint) with the
run configuration and a summary of the training log beside them.
"""

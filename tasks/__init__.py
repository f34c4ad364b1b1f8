"""Task definitions: the grasp-and-lift training task and the evaluation protocols."""

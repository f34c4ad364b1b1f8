"""Hand module: the learned hand policy's action stage (joint targets via Eq. 1, grasp score)."""

from bgr.hand.targets import action_to_joint_range, hand_targets, score_from_action, split_action

__all__ = ["action_to_joint_range", "hand_targets", "score_from_action", "split_action"]

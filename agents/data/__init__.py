"""Recorded data: rollout recording and offline training on episodes."""

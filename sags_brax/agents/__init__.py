"""Policies: discrete soft Q-learning (``soft_q``)."""

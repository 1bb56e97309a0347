"""Mechanism learning (induction, self-play, learned samplers)."""

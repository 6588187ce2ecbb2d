"""The baselines that learn nothing of their own in HAPPO's way: the heuristic (and its search) and
stable-baselines3's PPO on the centralised view.
"""

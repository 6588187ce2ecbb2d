"""The environments built on the model (the vectorised core, its PettingZoo and Gymnasium views), the
rollout loop that plays a policy in them, its evaluation and the drawings of a scene.
"""

"""The learning agents: KAN layers, the actor networks, the HAPPO trainer, its buffer and the trained
policy, and the training entry point.
"""

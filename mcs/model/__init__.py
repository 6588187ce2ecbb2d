"""The system model of the paper: the scenario's constants, mobility, the channel, computing and energy,
Theorem 1, one slot's chain of outcomes and the layout of observations and actions.
"""

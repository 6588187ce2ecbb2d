"""What the book computes about decisions and runs: paired statistics, convergence, the upper bound and
its relaxation, the oracles.
"""

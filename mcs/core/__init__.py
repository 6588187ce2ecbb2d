"""The foundations: validation of inputs, atomic files, the machine and its kernels, the random streams,
timing. Imports nothing else of the package.
"""

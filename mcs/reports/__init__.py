"""The book's tables and figures, made from result records: plotting, tables, comparisons, the reports
of the benchmarks and the sweeps.
"""

"""Evaluation: the evaluator, episode metrics, baselines, tables, plots and the report."""

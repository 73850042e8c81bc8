"""Canned problem definitions, imported as ``netdesign.problems`` (TOML files in ``problems/data``) and their validating loader."""

from .loader import DATA_DIR, Problem, available_problems, load_problem, parse_weights, weighted_graph

__all__ = ["DATA_DIR", "Problem", "available_problems", "load_problem", "parse_weights", "weighted_graph"]

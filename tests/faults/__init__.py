"""Fault and attack corpus: every hostile or broken input the tests build, and what hoil must do with it."""
